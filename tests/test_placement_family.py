"""The widened placement family (issue 15): its ranges, a sample meeting every claim, the docs
writer; the claims that mean the same on any path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines import placement_family as pf
from baselines.batch_rollout import rollout_batch
from baselines.paper_run import compute_metrics, round_trips
from baselines.scripted import rollout
from carformation_env.control.paths import PathSpec, path_eval
from carformation_env.scenario import paper_scenario


def test_family_covers_the_issue_ranges_with_a_disjoint_held_out_part():
    tuned, held = pf.family("tuned"), pf.family("held-out")
    for part in (tuned, held):
        st = [p for _, p, _ in part if p["kind"] == "static"]
        assert min(p["dy"] for p in st) <= -0.45 and max(p["dy"] for p in st) >= 0.45
        assert {"none", "paper"} <= {p["flank"] for p in st}
        assert any(p["kind"] == "crossing" for _, p, _ in part)
    st = [p for _, p, _ in tuned if p["kind"] == "static"]
    assert min(p["dy"] for p in st) == -0.5 and max(p["dy"] for p in st) == 0.5
    assert min(p["radius"] for p in st) == 0.2 and max(p["radius"] for p in st) == 0.5
    assert not {lb for lb, _, _ in tuned} & {lb for lb, _, _ in held}
    assert len(pf.family()) == len(tuned) + len(held)
    with pytest.raises(ValueError, match="part"):
        pf.family("test")


def test_a_sample_of_the_family_meets_every_claim():
    # an obstacle dead on the path, the smallest and the largest radius, the flanks, a crossing
    # obstacle from either side; tuned and held-out members
    want = {"dy=+0.00 r=0.35 flank=paper", "dy=-0.50 r=0.20 flank=none",
            "dy=+0.35 r=0.50 flank=paper", "dy=+0.05 r=0.25 flank=closer",
            "dy=-0.25 r=0.45 flank=none", "v=0.30 from left  t=19.0s",
            "v=0.35 from right t=26.5s"}
    members = [m for m in pf.family() if m[0] in want]
    assert len(members) == len(want)
    rows = pf.evaluate(members)  # the compiled backend (tests/compiled checks it)
    failed = {r["label"]: [k for k, ok in r["claims"].items() if not ok] for r in rows
              if not r["all_claims_met"]}
    assert not failed
    assert all(r["round_trips"] == 1 and r["max_heading_deviation_deg"] < 90 for r in rows)


def test_the_prototype_calibration_fails_where_the_issue_says():
    # the spec-7 calibration (the previous default): the obstacle dead on the path stops the
    # group (never returns past convoy) and robots spin; a small obstacle chatters
    members = [m for m in pf.family("tuned", preset="prototype")
               if m[0] in ("dy=+0.00 r=0.35 flank=none", "dy=-0.10 r=0.20 flank=none")]
    rows = {r["label"]: r for r in pf.evaluate(members)}
    saddle = rows["dy=+0.00 r=0.35 flank=none"]
    assert not saddle["claims"]["formation_passes_and_returns"]
    assert saddle["max_heading_deviation_deg"] > 180
    assert rows["dy=-0.10 r=0.20 flank=none"]["round_trips"] >= 2


def test_forward_guard_stops_the_crossing_robot_spinning(monkeypatch):
    # 0.3 m/s from the left, crossing at 22 s: the robot field pushed a convoy robot turned
    # 70 deg off the path backwards; reversing, it turned round (457 deg) without the forward
    # guard (ControllerParams.forward_guard, docs/model.md deviation 36)
    import dataclasses

    from carformation_env import presets

    # guarded and unguarded both without the obstacle look-ahead (deviation 38), with Table 1's
    # k_p = 3 (deviation 41) and the slots in the predecessors' frames (deviation 42), as when
    # the spin was found: with the look-ahead the field pushes the robots out of the obstacle's
    # way early and this robot is no longer pushed backwards (71 deg without the forward
    # guard); and without the blend speed limit (deviation 40), which changes the blend's
    # timing (83 deg without the forward guard); with the later deviations no run of the two
    # families spins without the forward guard (session 10)
    member = [m for m in pf.family("tuned") if m[0] == "v=0.30 from left  t=22.0s"]
    pre = presets.get_preset()
    now = dataclasses.replace(pre, field=dataclasses.replace(pre.field, obstacle_lookahead=0.0,
                                                             k_p=3.0),
                              switching=dataclasses.replace(pre.switching,
                                                            blend_slot_angle=math.inf),
                              formation=dataclasses.replace(pre.formation, slot_frame_path=0.0))
    monkeypatch.setitem(presets.PRESETS, pre.name, now)
    guarded = pf.evaluate(member)[0]
    off = dataclasses.replace(now, controller=dataclasses.replace(pre.controller,
                                                                  forward_guard=0.0))
    monkeypatch.setitem(presets.PRESETS, pre.name, off)
    unguarded = pf.evaluate(member)[0]
    assert unguarded["max_heading_deviation_deg"] > 360.0
    assert guarded["max_heading_deviation_deg"] < 120.0
    assert guarded["round_trips"] == 1


def test_lookahead_keeps_a_head_on_obstacle_clear(monkeypatch):
    # an obstacle coming head-on at 0.2 m/s, 0.1 m left of the path: closing at 0.7 m/s it
    # crossed the 1.5 m cut-off less than 3 s before contact, and the robots ran into it
    # (clearance below 0 without FieldParams.obstacle_lookahead, deviation 38)
    import dataclasses

    from baselines import stress_family as sf
    from carformation_env import presets

    member = [m for m in sf.family("tuned") if m[0] == "head-on v=0.20 dy=+0.10"]
    met = pf.evaluate(member)[0]
    pre = presets.get_preset()
    off = dataclasses.replace(pre, field=dataclasses.replace(pre.field, obstacle_lookahead=0.0))
    monkeypatch.setitem(presets.PRESETS, pre.name, off)
    late = pf.evaluate(member)[0]
    R_o = pre.field.R_o
    assert late["min_obstacle_clearance_m"] < 0.0 and not late["all_claims_met"]
    assert met["min_obstacle_clearance_m"] > R_o + 0.3
    assert met["all_claims_met"] and met["max_heading_deviation_deg"] < 90


def test_markdown_and_write_docs(tmp_path):
    rows = [{"label": "x", "kind": "static", "part": "tuned", "dy": 0.1, "radius": 0.3,
             "flank": "none", "claims": {k: k != "drives_forward" for k in pf.SHORT},
             "all_claims_met": False}]
    text = pf.markdown(rows, "paper-calibrated", "numpy", "python -m baselines.placement_family")
    assert "| tuned | static | 1 | 0 (0 %) |" in text and "no (theta)" in text
    doc = tmp_path / "d.md"
    doc.write_text(f"head\n{pf.BEGIN}\nold\n{pf.END}\ntail\n")
    pf.write_docs(doc, text)
    out = doc.read_text()
    assert out.startswith("head\n") and out.endswith("tail\n") and "old" not in out
    assert "no (theta)" in out
    plain = tmp_path / "plain.md"
    plain.write_text("no markers\n")
    with pytest.raises(ValueError, match="placement-family"):
        pf.write_docs(plain, text)


def test_round_trips():
    assert round_trips([0]) == 0
    assert round_trips([0, 1, 2, 1, 0]) == 1
    assert round_trips([0, 2, 0]) == 1
    assert round_trips([0, 1, 2, 1, 2, 1, 2, 1, 0]) == 3
    assert round_trips([0, 1, 0, 1, 0]) == 2


def test_claims_on_an_arc_are_judged_against_the_path():
    # No obstacle, a 12 m-radius arc: the body angle leaves +-90 deg in the world frame, but no
    # robot is far off the path's heading, and the run settles against itself.
    arc = PathSpec("circle", center=(0.0, 12.0), radius=12.0, speed=0.5,
                   start_angle=-math.pi / 2)
    sc = paper_scenario(obstacles=(), leader_path=arc, duration=45.0)
    log = rollout(sc)
    m = compute_metrics(log, sc, reference=log)
    assert m["max_abs_theta_deg"] > 90.0
    assert m["max_heading_deviation_deg"] < 30.0
    assert m["claims"]["drives_forward"] and m["claims"]["errors_settle_within_30s"]
    # the path-rate feed-forward removes the chain's steady error on the arc (docs/model.md)
    assert log["formation_error"][600:, 1:].max() < 0.01
    proto = rollout_batch([sc.replace(preset="prototype")], "numpy")[0]
    assert 0.2 < proto["formation_error"][600:, 1:].max() < 0.35
    with pytest.raises(ValueError, match="reference"):
        compute_metrics(log, sc, reference={"formation_error": np.zeros((3, 7))})


def test_batch_rollout_matches_the_single_rollout():
    sc = paper_scenario(duration=20.0)
    single = rollout(sc)
    batch = rollout_batch([sc, sc.replace(obstacles=())], "numpy")
    for k in ("robots", "formation_error", "nearest_obstacle_clearance"):
        assert np.allclose(batch[0][k], single[k], rtol=1e-9, atol=1e-9)
    assert np.array_equal(batch[0]["mode"], single["mode"])
    assert compute_metrics(batch[0], sc)["mode_sequence"] == \
        compute_metrics(single, sc)["mode_sequence"]


def test_loosen_signal_sees_an_obstacle_beside_the_convoy_where_the_wings_would_be():
    from carformation_env import world
    from carformation_env.scenario import ObstacleSpec

    # in convoy, an obstacle 1.8 m to the side of the leader: out of the convoy's range, but
    # where the double line's columns and the arrowhead's wings would pass
    sc = paper_scenario(obstacles=(ObstacleSpec((-1.0, 1.8), 0.25),),
                        initial_formation="convoy")
    st = world.reset(sc, np.random.default_rng(0))
    assert world.scripted_command(st, sc)[1].switch_signal == 0.0
    assert world.loosen_signal(st, sc) > 0.5 * 1.0  # the double line would fire: stay
    far = sc.replace(obstacles=(ObstacleSpec((-1.0, 6.0), 0.25),))
    assert world.loosen_signal(world.reset(far, np.random.default_rng(0)), far) == 0.0
    # level 0 has nothing looser
    arrow = sc.replace(initial_formation="arrowhead")
    assert world.loosen_signal(world.reset(arrow, np.random.default_rng(0)), arrow) == 0.0


def _evaluate_with(monkeypatch, member, base, group: str, **fields):
    """``pf.evaluate(member)``'s row under the preset ``base`` with ``fields`` of its ``group``
    (controller, field, switching, formation) replaced, for the rest of the test."""
    import dataclasses

    from carformation_env import presets

    changed = dataclasses.replace(getattr(base, group), **fields)
    monkeypatch.setitem(presets.PRESETS, base.name, dataclasses.replace(base, **{group: changed}))
    return pf.evaluate(member)[0]


def test_robot_spring_keeps_bodies_apart_on_a_12_m_circle(monkeypatch):
    """``FieldParams.k_p`` = 20 N m (deviation 41): on a 12 m circle at 0.5 m/s with an obstacle
    0.25 m outside the path where the leader is at 20 s, the wing robots converging in the
    arrowhead -> convoy blend overlapped with Table 1's 3 N m; with 20 they keep apart."""
    from carformation_env import presets
    from carformation_env.scenario import ObstacleSpec

    path = PathSpec("circle", center=(0.0, 12.0), radius=12.0, speed=0.5)
    p, v, _ = (np.asarray(x) for x in path_eval(path, 20.0))
    pos = p - 0.25 * np.array([-v[1], v[0]]) / np.hypot(*v)
    sc = paper_scenario(leader_path=path, obstacles=(ObstacleSpec(tuple(map(float, pos)), 0.3),),
                        duration=80.0)
    member = [("circle R=12", {}, sc)]
    pre = presets.get_preset()
    assert pre.field.k_p == 20.0
    met = pf.evaluate(member)[0]
    weak = _evaluate_with(monkeypatch, member, pre, "field", k_p=3.0)
    assert weak["body_overlap_steps"] > 0 and weak["min_center_distance_m"] < 0.3
    assert met["body_overlap_steps"] == 0 and met["min_center_distance_m"] > 0.3
    assert met["all_claims_met"]


def test_passage_pending_while_a_robot_closes_on_an_obstacle():
    """``world.passage_pending``: within the clearance and closing (static: ahead along the
    robot's motion; moving: the relative velocity), not once the robot is past or the obstacle
    moves away faster than the robot follows."""
    from carformation_env import batched, world
    from carformation_env.scenario import ObstacleSpec

    sc = paper_scenario(obstacles=(ObstacleSpec((3.0, 1.0), 0.3),), initial_formation="convoy")
    st = world.reset(sc, np.random.default_rng(0))  # robots at x <= 0 moving +x at 0.5 m/s
    d = np.hypot(*(np.asarray(sc.obstacles[0].position) - st.robots[0, :2])) - 0.3
    assert world.passage_pending(st, d + 0.05) and not world.passage_pending(st, d - 0.05)
    behind = sc.replace(obstacles=(ObstacleSpec((-9.0, 1.0), 0.3),))
    sb = world.reset(behind, np.random.default_rng(0))
    assert not world.passage_pending(sb, 50.0)  # every robot is moving away from it
    fleeing = sc.replace(obstacles=(ObstacleSpec((3.0, 1.0), 0.3, velocity=(0.8, 0.0)),))
    sf_ = world.reset(fleeing, np.random.default_rng(0))
    assert not world.passage_pending(sf_, 50.0)  # it outruns the robots: the gap opens
    assert world.passage_pending(batched.stack([st, sb]), d + 0.05).tolist() == [True, False]


def test_passage_clearance_stops_the_sinusoid_chattering(monkeypatch):
    """The shipped sinusoid with an obstacle at t = 30 s, 0.2 m right of the path (the slots in
    the predecessors' frames, deviation 42 off, as when it was found): the rigid double line on
    the leader's heading predicted a quiet signal while the convoy's last two robots still
    closed on the obstacle; it loosened and tightened again (two round trips). With
    ``passage_clearance`` it loosens once, after the last robot is past. With the shipped
    preset the polyline with its obstacle at 23 s, 0.1 m left, chatters so without it."""
    import dataclasses

    from baselines import stress_family as sf
    from carformation_env import presets

    pre = presets.get_preset()
    assert pre.switching.passage_clearance > 0

    def run(label, preset):
        monkeypatch.setitem(presets.PRESETS, pre.name, preset)
        return pf.evaluate([m for m in sf.family("all") if m[0] == label])[0]

    def without(preset):
        return dataclasses.replace(preset, switching=dataclasses.replace(
            preset.switching, passage_clearance=0.0))

    body = dataclasses.replace(pre, formation=dataclasses.replace(pre.formation,
                                                                  slot_frame_path=0.0))
    met, old = run("sinusoid t=30s dy=-0.20", body), run("sinusoid t=30s dy=-0.20", without(body))
    assert old["round_trips"] == 2 and not old["claims"]["one_round_trip"]
    assert met["round_trips"] == 1 and met["all_claims_met"]
    now, off = run("polyline t=23s dy=+0.10", pre), run("polyline t=23s dy=+0.10", without(pre))
    assert off["round_trips"] == 2 and now["round_trips"] == 1


def test_leader_wait_stops_the_circle_run_spinning(monkeypatch):
    # the shipped 5 m circle, obstacle 0.2 m outside the path at t = 16 s: with the clock's
    # reference the leader was pinned at the obstacle while its point ran on round the circle,
    # passed the heading guard's angle and turned round (388 deg), the followers with it (404);
    # the reference that waits (ControllerParams.leader_wait) keeps every robot within 180 deg
    import dataclasses

    from baselines import stress_family as sf
    from baselines.paper_run import clock_heading_deviation, heading_deviation
    from carformation_env import presets

    label = "circle   t=16s dy=-0.20"
    sc = next(m for m in sf.family("tuned") if m[0] == label)[2]
    waits = rollout_batch([sc])[0]
    pre = presets.get_preset()
    assert math.isfinite(pre.controller.leader_wait)
    off = dataclasses.replace(pre, controller=dataclasses.replace(pre.controller,
                                                                  leader_wait=math.inf))
    monkeypatch.setitem(presets.PRESETS, pre.name, off)
    clock = rollout_batch([sc])[0]
    # against the path's heading at the clock's time (the measure these numbers were taken on)
    dev_wait = np.degrees(np.abs(clock_heading_deviation(waits, sc))).max(axis=0)
    dev_clock = np.degrees(np.abs(clock_heading_deviation(clock, sc))).max(axis=0)
    assert dev_clock.max() > 360.0 and dev_clock[0] > 360.0  # the leader turned round
    assert dev_wait.max() < 180.0 and dev_wait[0] < 120.0
    # and against the path's heading at each robot's place (the claims' and spinning measure)
    dev_wait = np.degrees(np.abs(heading_deviation(waits, sc))).max(axis=0)
    dev_clock = np.degrees(np.abs(heading_deviation(clock, sc))).max(axis=0)
    assert dev_clock.max() > sf.SPIN_DEG and dev_clock[0] > sf.SPIN_DEG
    assert dev_wait.max() < 90.0 and dev_wait[0] < 90.0


def test_the_stress_family_covers_the_kinds_a_user_would_try():
    from baselines import stress_family as sf

    tuned, held = sf.family("tuned"), sf.family("held-out")
    assert not {lb for lb, _, _ in tuned} & {lb for lb, _, _ in held}
    for part in (tuned, held):
        assert {p["kind"] for _, p, _ in part} == set(sf.KINDS)
        assert {sc.n_robots for _, p, sc in part if p["kind"] == "robots"} == {3, 5, 9, 12}
        assert {p["motion"] for _, p, _ in part if p["kind"] == "moving"} == \
            {"crossing", "head-on", "overtaking"}
        assert {sc.leader_path.kind for _, p, sc in part if p["kind"] == "curved"} == \
            {"circle", "sinusoid", "polyline"}
        seq = [(p, sc) for _, p, sc in part if p["kind"] == "sequence"]
        assert {p["count"] for p, _ in seq} == {2, 3}
        assert all(p["passages"] == len(sc.obstacles) for p, sc in seq)
    # a curved member's obstacle sits on the path where the leader is at t_obstacle
    _, p, sc = next(m for m in tuned if m[1]["kind"] == "curved")
    lp = np.asarray(path_eval(sc.leader_path, p["t_obstacle"])[0])
    assert np.hypot(*(np.asarray(sc.obstacles[0].position) - lp)) == pytest.approx(abs(p["dy"]))
    with pytest.raises(ValueError, match="part"):
        sf.family("test")


def test_stress_runs_last_long_enough_to_judge_settling():
    """A run cut off less than the settling window after its last switch cannot show settling:
    every member lasts AFTER_MEETING past its leader's (last) meeting, and the late members'
    last switch is at least SETTLE_WINDOW before the end."""
    from baselines import stress_family as sf
    from baselines.paper_run import SETTLE_WINDOW

    members = sf.family("all")
    for _, p, sc in members:
        assert sc.duration >= 70.0
        if p["kind"] == "curved":
            assert sc.duration == pytest.approx(p["t_obstacle"] + sf.AFTER_MEETING)
        if p["kind"] == "robots":
            assert sc.duration == sf.ROBOTS_DURATION
    late = [m for m in members if m[1]["kind"] == "curved" and m[1]["t_obstacle"] == 30.0
            and m[1]["path"] != "circle"] + \
        [m for m in members if m[1]["kind"] == "robots" and m[1]["n"] == 12][:2]
    for row, (_, _, sc) in zip(pf.evaluate(late), late, strict=True):
        switch = row["mode_sequence"][-1][1]
        assert row["mode_sequence"][-1][0] == "arrowhead"
        assert switch + SETTLE_WINDOW <= sc.duration, row["label"]


def test_obstacles_in_sequence_allow_one_round_trip_each():
    # two obstacles 12 m apart: at most one round trip each is allowed (two passages); the
    # passage clearance holds the convoy between them, so it passes both in one
    from baselines import stress_family as sf

    member = [m for m in sf.family("held-out")
              if m[0] == "2 obstacles 12 m apart dy=+0.25,-0.15"]
    row = pf.evaluate(member)[0]
    assert row["passages"] == 2 and 1 <= row["round_trips"] <= 2
    assert row["claims"]["one_round_trip"] and row["all_claims_met"]
    assert row["max_heading_deviation_deg"] < 90
    text = sf.markdown([{**row, "part": "tuned", "all_claims_met": False,
                         "claims": {**row["claims"], "drives_forward": False}}],
                       "paper-calibrated", "compiled", "python -m baselines.stress_family")
    assert "| tuned | sequence | 1 | 0 (0 %) | 0 |" in text
    assert (f"| tuned | 2 obstacles 12 m apart dy=+0.25,-0.15 | theta | {row['round_trips']} / 2 |"
            in text)


def test_slot_frame_lets_twelve_robots_settle(monkeypatch):
    """``FormationParams.slot_frame_path`` = 0.5 (deviation 42): twelve robots passing an
    obstacle 0.1 m left of the path (a stress family member) settle within 30 s of the last
    switch; with each slot turned by its predecessor's heading alone (eq (19)/(20), w = 0) the
    heading swings passed down the chain keep the rear robots off their slots for longer."""
    from baselines import stress_family as sf
    from carformation_env import presets

    member = [m for m in sf.family("all") if m[0].startswith("N=12 dy=+0.10 r=0.30 flank=none")]
    assert len(member) == 1
    pre = presets.get_preset()
    assert pre.formation.slot_frame_path == 0.5
    met = pf.evaluate(member)[0]
    slow = _evaluate_with(monkeypatch, member, pre, "formation", slot_frame_path=0.0)
    assert met["all_claims_met"]
    assert not slow["claims"]["errors_settle_within_30s"]
    late = slow["settle_after_last_switch_s"]
    assert late is None or late > met["settle_after_last_switch_s"] + 5.0
