"""baselines.chain_length: the measures of one run."""

from __future__ import annotations

import math

from baselines.chain_length import main, run


def test_a_short_chain_recovers_and_the_measures_are_the_runs(capsys):
    r = run(5, "convoy", seed=0, steps=300)  # 15 s from a +-0.3 m, +-10 deg start
    assert r["final_max"] < 0.2 and r["rms_last_10s"] < 0.2
    # the perturbed start turns robots by up to 10 deg, the leader drives straight along +x
    assert 0.0 < r["theta_max_deg"] < 45.0
    assert math.isfinite(r["rms_last_10s"])
    main(["--sizes", "3", "--seeds", "0", "--steps", "240", "--formations", "arrowhead"])
    row = capsys.readouterr().out.strip().splitlines()[-1]
    assert row.startswith("| 3 | arrowhead |") and row.endswith("| 1/1 |")
