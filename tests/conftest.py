import os

import pytest
import torch

torch.set_num_threads(int(os.environ.get("TORCHRC_TEST_THREADS", "1")))


@pytest.fixture(scope="session")
def robot():
    import torchrc

    return torchrc.load_robot("asimo")
