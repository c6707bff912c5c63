import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def robot():
    from smartgait.robot.description import RobotDescription

    return RobotDescription.load()
