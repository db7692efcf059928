"""Shared set-up of the real-time tests: the Fig 9 scenario, short, and an in-process rig."""

import dataclasses
from pathlib import Path

import pytest

from arfic.plant.sensors import SensorParams
from arfic.rt.rig import RigPlant, SimRig
from arfic.rt.transport import FaultyLink, LoopbackLink, PacketTransport
from arfic.simulation.scenario import load_scenario

FIG09 = Path(__file__).resolve().parents[2] / "src/arfic/experiments/scenarios/fig09_arfic.toml"


@pytest.fixture(scope="session")
def fig09():
    return load_scenario(FIG09)


@pytest.fixture(scope="session")
def fig09_resolved(fig09):
    return fig09.resolve()


def _short(sc, duration, profile=None):
    sc = dataclasses.replace(sc, duration=duration)
    if profile:
        sc = dataclasses.replace(sc, sensors=SensorParams(profile=profile))
    return sc


def _loopback(sc_resolved, n, *, kill_after=None, faults=None, seed=0):
    rig = SimRig(RigPlant(sc_resolved, n), sc_resolved.dt, kill_after=kill_after)
    link = LoopbackLink(rig)
    if faults is not None:
        link = FaultyLink(link, recv=faults, seed=seed)
    return PacketTransport(link, describe="loopback"), rig


@pytest.fixture
def short():
    """``short(scenario, duration, profile=None)``: the scenario shortened (and its sensors changed)."""
    return _short


@pytest.fixture
def loopback():
    """``loopback(resolved, n, kill_after=, faults=, seed=)``: a transport to an in-process rig, and the rig."""
    return _loopback
