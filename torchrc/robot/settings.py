"""The numbers that define the whole-body controller: settings, default posture, joint weights."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

__all__ = ["DEFAULT_POSTURE", "DEFAULT_WEIGHTS", "ControllerSettings"]

#: Default posture (radians / metres) by joint name; joints not listed default to 0 (clamped).
DEFAULT_POSTURE: dict[str, float] = {
    "hip_z": -0.02,
    "hip_yaw": 0.0, "hip_pitch": 0.0, "hip_roll": 0.0,
    "head_pan": 0.0,
    "l_shoulder_pitch": -0.27, "l_shoulder_roll": 0.21, "l_shoulder_yaw": 0.06,
    "l_elbow": -1.27, "l_wrist": 0.0,
    "r_shoulder_pitch": -0.27, "r_shoulder_roll": -0.21, "r_shoulder_yaw": -0.06,
    "r_elbow": -1.27, "r_wrist": 0.0,
}

#: Joint weights by joint name (the W of the weighted pseudo-inverse and posture cost); default 1.
DEFAULT_WEIGHTS: dict[str, float] = {
    "hip_z": 40.0,
    "hip_yaw": 4.0, "hip_pitch": 4.0, "hip_roll": 4.0,
}


@dataclass(frozen=True)
class ControllerSettings:
    """All numbers that define the controller's behaviour (hashed into the data cache key)."""

    rate_hz: float = 5.0          # target sample rate (paper: 5 Hz)
    substeps: int = 10            # integration substeps per sample (dt = 20 ms)
    damping: float = 0.01         # λ₀ (m): minimum damping of the pseudo-inverse
    error_damping: float = 1.0    # c_e: λ² grows with the squared task error (LM damping)
    nullspace_eps: float = 1e-9   # ε of the null-space projector
    nullspace_gain: float = 10.0  # α / dt (1/s): rate of the pull to the default posture
    limit_margin: float = 0.1     # joint-limit avoidance margin, fraction of each range
    limit_gain: float = 3.0       # κ: stiffness of the limit avoidance relative to the pull
    speed_scale: float = 1.0      # fraction of the robot's velocity limits allowed
    gaze_joint: str | None = "head_pan"
    default_posture: tuple = field(default_factory=tuple)  # (n,) in joint order
    weights: tuple = field(default_factory=tuple)          # (n,) in joint order

    def as_dict(self) -> dict:
        """The settings as a plain dict (field name -> value)."""
        return asdict(self)

    def validate(self) -> None:
        """``ValueError`` naming the first setting out of its range."""
        if self.rate_hz <= 0 or self.substeps < 1:
            raise ValueError(f"rate_hz must be > 0 and substeps >= 1, got {self.rate_hz}, "
                             f"{self.substeps}")
        if not 0 <= self.limit_margin < 0.5:
            raise ValueError(f"limit_margin must be in [0, 0.5), got {self.limit_margin}")
        for name in ("damping", "error_damping", "nullspace_eps", "limit_gain"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("nullspace_gain", "speed_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
