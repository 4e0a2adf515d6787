import os

import pytest
import torch

torch.set_num_threads(int(os.environ.get("TORCHRC_TEST_THREADS", "1")))
# Ray on the loopback interface only (else it replaces 127.0.0.1 by the machine's address); set
# before ray is first imported, inherited by every process the tests start
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


@pytest.fixture(scope="session")
def robot():
    import torchrc

    return torchrc.load_robot("asimo")
