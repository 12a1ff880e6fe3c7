"""The launcher's plant: plan tracking (deviation D20) for --fdm jsbsim, and in real time for both vehicles."""

from __future__ import annotations

import argparse

from formation_bringup.commands.launch import (
    POINT_MASS_REALTIME_TRACK_KP,
    POINT_MASS_REALTIME_TRACK_KV,
    node_specs,
    plant_spec,
    repo_root,
)


def _spec(mode: str | None, fdm: str = "jsbsim"):
    args = argparse.Namespace(fdm=fdm, aircraft="c172x", airframe=None)
    if mode is not None:
        args.mode = mode
    return plant_spec(args, str(repo_root() / "scenarios" / "c172x_contrast.yaml"))


def test_jsbsim_tracks_the_plan_in_every_mode_the_point_mass_in_real_time_only() -> None:
    for spec in (_spec(None), _spec("lockstep"), _spec("realtime")):  # formation simulate has no mode: lockstep
        assert spec.tracking.active and (spec.track_kp, spec.track_kv) == (0.3, 1.0)
        assert (spec.mismatch_ki, spec.mismatch_ki_vertical) == (0.0, 1.0)
        assert spec.agent_parameters()["track_kv"] == 1.0
        # D21: the aircraft kept apart from 2 x the collision distance (2 x 2 x agent_radius 6 m) in
        assert (spec.agent_parameters()["track_sep_distance"], spec.track_sep_lag) == (24.0, 0.9)
        assert spec.separation(6.0, 3.0).active
    # the point-mass vehicle in lockstep equals the ideal plant: it re-plans, bit-identical to before
    point_mass = _spec("lockstep", fdm="point-mass")
    assert not point_mass.tracking.active and point_mass.agent_parameters() == {}
    assert not point_mass.separation(6.0, 3.0).active
    # ... and in real time, where the chain's latency makes it lag, it tracks its plan
    realtime = _spec("realtime", fdm="point-mass")
    assert realtime.tracking.active
    assert (realtime.track_kp, realtime.track_kv) == (POINT_MASS_REALTIME_TRACK_KP, POINT_MASS_REALTIME_TRACK_KV)
    assert realtime.agent_parameters()["track_kp"] == POINT_MASS_REALTIME_TRACK_KP


def test_the_agents_get_the_tracking_parameters_and_only_those() -> None:
    params = _spec("lockstep").agent_parameters()
    argv = [a for s in node_specs("s.yaml", 3, "proposed", "lockstep", plant="mavlink", agent_parameters=params)
            if s.name.startswith("uav") for a in s.argv]  # fmt: skip
    assert argv.count("track_kp:=0.3") == 3 and argv.count("track_clip_along:=false") == 3
    assert argv.count("track_sep_distance:=24.0") == 3 and argv.count("track_sep_lag:=0.9") == 3
    plain = [a for s in node_specs("s.yaml", 3, "proposed", "lockstep", plant="mavlink") for a in s.argv]
    assert not any(a.startswith("track_") for a in plain)
