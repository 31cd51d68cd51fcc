"""benchmarks/ardupilot.py's variants (issue 13): a frame flown with a profile file (an
identified or tuned one) and a mission from a file (tuned gains), under a tag of their own,
into a results file of their own. No ArduPilot needed."""

from __future__ import annotations

from pathlib import Path as FsPath

import pytest

from tests.support.benchmarks import load_benchmark

ROOT = FsPath(__file__).resolve().parent.parent
PROFILE = ROOT / "benchmarks" / "results" / "ardupilot-motorboat-identified.yaml"
MISSION = ROOT / "missions" / "paper-case2-line.yaml"


bench = load_benchmark("ardupilot")


def test_a_variant_flies_the_given_profile_and_mission_under_its_own_ids(tmp_path) -> None:
    args = bench.parse_args(
        ["--mission", "paper-case2-line", "--output", "manual-rc", "--env", "calm",
         "--vessel", f"motorboat={PROFILE}", "--mission-file", f"paper-case2-line={MISSION}",
         "--tag", "identified", "--out", str(tmp_path / "variant.md")]
    )  # fmt: skip
    cases = bench.select_cases(bench.all_cases(), args.mission, None, args.output, args.env)
    variant = bench.with_variant(cases, args.vessel, args.mission_file, args.tag)
    # the skid frame has no profile file and the mission is the same for both: both kept,
    # the skid case with its built-in profile
    ids = sorted(c.id for c in variant)
    assert ids == [
        "paper-case2-line/motorboat-skid/manual-rc/calm/identified",
        "paper-case2-line/motorboat/manual-rc/calm/identified",
    ]
    rudder = next(c for c in variant if c.frame == "motorboat")
    assert rudder.profile == str(PROFILE.resolve())
    assert rudder.mission_file == MISSION.resolve()
    skid = next(c for c in variant if c.frame == "motorboat-skid")
    assert skid.profile == "ardupilot-motorboat-skid"
    # only the profile: the cases it does not apply to are not repeated
    only = bench.with_variant(cases, {"motorboat": str(PROFILE)}, {}, "identified")
    assert [c.frame for c in only] == ["motorboat"]
    # the table tells the variant's rows from the plain ones
    row = {
        "mission": "paper-case2-line",
        "env": "calm",
        "frame": "motorboat",
        "output": "manual-rc",
        "variant": "identified",
        "status": "error",
        "error": "x",
    }
    assert "motorboat [identified]" in bench.table_markdown([row])[2]
    # a file of variants says what each flew, and leaves out issue 12's goals (plain rows)
    row.update(profile=str(PROFILE), mission_path=str(MISSION), id="x/identified")
    text = bench.markdown([row])
    assert "`identified`: profile `benchmarks/results/ardupilot-motorboat-identified.yaml`" in text
    assert "mission `missions/paper-case2-line.yaml`" in text
    assert "Issue 12's goals" not in text


def test_a_variant_needs_a_tag_and_an_output_file_of_its_own(capsys) -> None:
    with pytest.raises(SystemExit):
        bench.parse_args(["--vessel", f"motorboat={PROFILE}", "--out", "x.md"])
    assert "need --tag" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.parse_args(["--vessel", f"motorboat={PROFILE}", "--tag", "t"])
    assert "an --out of their own" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.parse_args(["--vessel", "catamaran=x.yaml", "--tag", "t", "--out", "x.md"])
    assert "KEY one of" in capsys.readouterr().err
