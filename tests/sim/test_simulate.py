"""The generated SACSoN social force dataset: schema, paper set-up, files, CLI."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from cli.cmd_simulate import command
from huron_data.errors import DatasetError, UsageError
from huron_data.format.schema import check_table
from huron_data.sim.simulate import (
    SimulateOptions,
    generate_scenarios,
    initial_states,
    load_simulation,
    min_robot_ped_distance,
    run_simulate,
    simulation_arrays,
    write_simulation,
)
from huron_data.sim.social_force import SocialForceParams
from huron_data.stage import OptionError

N = 120


@pytest.fixture(scope="module")
def table():
    return generate_scenarios(n_scenarios=N, seed=7)


@pytest.fixture(scope="module")
def arrays(table):
    return simulation_arrays(table)


def test_table_has_declared_schema_and_row_layout(table):
    check_table(table, "sim_social_force")
    assert len(table) == N * 81 * 2
    head = table.slice(0, 4).to_pydict()
    assert head["scenario"] == [0, 0, 0, 0]
    assert head["step"] == [0, 0, 1, 1]
    assert head["agent"] == [0, 1, 0, 1]
    np.testing.assert_allclose(head["t_s"], [0, 0, 1 / 3, 1 / 3])


def test_paper_setup_circles_speeds_opposite_goals(arrays):
    pos, vel, goal = arrays["pos"], arrays["vel"], arrays["goal"]
    start = pos[:, 0]
    np.testing.assert_allclose(np.linalg.norm(start[:, 0], axis=-1), 2.0, atol=1e-12)  # robot circle
    np.testing.assert_allclose(np.linalg.norm(start[:, 1], axis=-1), 5.3, atol=1e-12)  # pedestrian circle
    np.testing.assert_allclose(np.linalg.norm(vel[:, 0, 0], axis=-1), 0.3, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(vel[:, 0, 1], axis=-1), 0.8, atol=1e-12)
    np.testing.assert_allclose(goal[:, 1], -start[:, 1], atol=1e-12)  # pedestrian: opposite side
    # initial velocity points at the goal
    to_goal = goal - start
    cos = np.sum(vel[:, 0] * to_goal, -1) / np.linalg.norm(vel[:, 0], axis=-1) / np.linalg.norm(to_goal, axis=-1)
    np.testing.assert_allclose(cos, 1.0, atol=1e-12)
    # start angles spread over the whole circle
    angles = np.arctan2(start[:, :, 1], start[:, :, 0])
    assert np.ptp(angles[:, 0]) > 5.5 and np.ptp(angles[:, 1]) > 5.5


def test_robot_goal_is_shortened_on_its_chord(arrays):
    start, goal = arrays["pos"][:, 0, 0], arrays["goal"][:, 0]
    original = -start
    f = np.linalg.norm(goal - start, axis=-1) / np.linalg.norm(original - start, axis=-1)
    assert np.all((f >= 0.3 - 1e-12) & (f <= 1.0 + 1e-12))
    assert f.std() > 0.1 and f.min() < 0.45  # really random, often before the origin
    chord = (original - start) / 4.0
    lateral = (goal - start)[:, 0] * chord[:, 1] - (goal - start)[:, 1] * chord[:, 0]
    np.testing.assert_allclose(lateral, 0.0, atol=1e-12)


def test_agents_reach_goals_and_keep_apart(arrays, table):
    pos, goal = arrays["pos"], arrays["goal"]
    final_gap = np.linalg.norm(pos[:, -1] - goal, axis=-1)
    assert np.mean(final_gap[:, 1] < 0.25) > 0.95  # pedestrians arrive (80 steps = 26.7 s)
    assert np.mean(final_gap[:, 0] < 0.5) > 0.9  # the robot stops at its shortened goal
    d = min_robot_ped_distance(table)
    assert d.min() > 0.3
    assert np.median(d) < 1.5  # they do interact near the origin


def test_shorten_fraction_zero_keeps_original_goals():
    pos, _, goal, _, original = initial_states(SimulateOptions(n_scenarios=50, shorten_fraction=0.0))
    np.testing.assert_allclose(goal[:, 0], original)
    np.testing.assert_allclose(goal[:, 0], -pos[:, 0])


def test_deterministic_for_a_seed_and_independent_of_batch_size():
    a = generate_scenarios(n_scenarios=30, steps=20, seed=3)
    b = generate_scenarios(n_scenarios=30, steps=20, seed=3, batch_size=7)
    c = generate_scenarios(n_scenarios=30, steps=20, seed=4)
    assert a.equals(b)
    assert not a.equals(c)


def test_write_and_load_round_trip(tmp_path, table):
    config = SimulateOptions(n_scenarios=N, seed=7)
    sidecar = write_simulation(tmp_path, table, config)
    assert {p.name for p in tmp_path.iterdir() if not p.name.startswith(".")} == {  # .writer.lock: hidden
        "social_force.parquet",
        "social_force.json",
        "social_force_examples.png",
    }
    assert (tmp_path / "social_force_examples.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    loaded, params = load_simulation(tmp_path)
    assert loaded.equals(table)
    assert params == sidecar == json.loads((tmp_path / "social_force.json").read_text())
    assert params["seed"] == 7
    assert params["counts"] == {"scenarios": N, "steps": 80, "agents": 2, "rows": len(table)}
    assert params["generator"]["ped_radius_circle"] == 5.3
    assert params["social_force"]["v0"] == 2.1


def test_load_missing_or_foreign_directory_is_a_dataset_error(tmp_path, table):
    with pytest.raises(DatasetError, match="does not exist"):
        load_simulation(tmp_path / "nope")
    with pytest.raises(DatasetError, match="social_force.parquet is missing"):
        load_simulation(tmp_path)
    write_simulation(tmp_path, table.slice(0, 162), SimulateOptions(n_scenarios=1, seed=7))
    doc = json.loads((tmp_path / "social_force.json").read_text())
    (tmp_path / "social_force.json").write_text(json.dumps({**doc, "format": "something/else"}))
    with pytest.raises(DatasetError, match="not a huron-sim document"):
        load_simulation(tmp_path)
    (tmp_path / "social_force.json").write_text(json.dumps(doc))
    pq.write_table(table.slice(0, 162).drop(["goal_x"]), tmp_path / "social_force.parquet")
    with pytest.raises(DatasetError, match="goal_x"):
        load_simulation(tmp_path)


def test_bad_config_names_the_setting():
    with pytest.raises(UsageError, match="shorten_range"):
        generate_scenarios(n_scenarios=2, shorten_range=(0.9, 0.2))
    with pytest.raises(UsageError, match="n_scenarios"):
        generate_scenarios(n_scenarios=0)


@pytest.mark.parametrize(
    "kwargs, option",
    [
        ({"n_scenarios": 0}, "n_scenarios"),
        ({"steps": 40000}, "steps"),
        ({"dt": 1.5}, "dt"),
        ({"ped_speed": -1.0}, "ped_speed"),
        ({"shorten_range": (0.9, 0.1)}, "shorten_range"),
        ({"shorten_fraction": 2.0}, "shorten_fraction"),
        ({"batch_size": 0}, "batch_size"),
        ({"force": SocialForceParams(tau=0.0)}, "tau"),
    ],
)
def test_options_errors_name_the_field(kwargs, option):
    with pytest.raises(OptionError) as info:
        SimulateOptions(**kwargs)
    assert info.value.option == option
    assert "--" not in str(info.value)


def test_run_simulate_reports_and_batch_size_is_how():
    assert SimulateOptions(batch_size=7).key == SimulateOptions().key
    assert "batch_size" not in SimulateOptions().to_json()
    assert SimulateOptions(seed=1).key != SimulateOptions().key


def test_run_simulate_writes_and_summarizes(tmp_path, table):
    report = run_simulate(tmp_path, SimulateOptions(n_scenarios=N, seed=7), progress=False)
    assert report.table.equals(table)
    d = min_robot_ped_distance(table)
    assert report.summary == {
        "scenarios": N,
        "steps": 80,
        "rows": len(table),
        "min_distance_m": {"min": d.min(), "median": np.median(d), "max": d.max()},
    }
    loaded, sidecar = load_simulation(tmp_path)
    assert loaded.equals(table) and sidecar == report.sidecar
    assert sidecar["format"] == "huron-sim" and sidecar["format_version"] == 1


def test_batches_on_a_process_pool_write_the_same_bytes(tmp_path):
    """One task per batch on the runner: two workers, or one, or another batch size, give the same files."""
    from huron_data.runner import LocalExecutor

    options = SimulateOptions(n_scenarios=50, steps=30, seed=5, batch_size=16)  # four batches
    serial = run_simulate(tmp_path / "serial", options, progress=False)
    pooled = run_simulate(tmp_path / "pooled", options, executor=LocalExecutor(2), progress=False)
    one_batch = run_simulate(tmp_path / "one", replace(options, batch_size=50, workers=3), progress=False)
    for name in ("social_force.parquet", "social_force.json", "social_force_examples.png"):
        expected = (tmp_path / "serial" / name).read_bytes()
        assert (tmp_path / "pooled" / name).read_bytes() == expected, name
        assert (tmp_path / "one" / name).read_bytes() == expected or name == "social_force.json", name
    assert pooled.table.equals(serial.table) and one_batch.table.equals(serial.table)
    assert pooled.summary == serial.summary
    # workers says where the batches run: not part of the key, not recorded; batch_size is recorded as before
    assert replace(options, workers=4).key == options.key
    assert "workers" not in serial.sidecar["generator"] and serial.sidecar["generator"]["batch_size"] == 16
    d = serial.summary["min_distance_m"]
    assert serial.lines() == [
        f"simulated 50 scenarios x 30 steps: 3100 rows in {tmp_path / 'serial'}; min robot-pedestrian distance [m] "
        f"min {d['min']:.3f} / median {d['median']:.3f} / max {d['max']:.3f}; {serial.seconds:.2f} s"
    ]


def test_cli_writes_files_and_summary(tmp_path):
    out = tmp_path / "sim"
    args = ["-o", str(out), "--scenarios", "20", "--steps", "30", "--seed", "2", "--no-progress"]
    result = CliRunner().invoke(command, args)
    assert result.exit_code == 0, result.output
    assert "simulated 20 scenarios x 30 steps: 1240 rows" in result.output
    assert "min robot-pedestrian distance" in result.output
    table, params = load_simulation(out)
    assert params["generator"]["steps"] == 30 and len(table) == 20 * 31 * 2


@pytest.mark.parametrize("args", [["--scenarios", "0"], ["--ped-speed", "-1"]])
def test_cli_bad_options_exit_2(tmp_path, args):
    result = CliRunner().invoke(command, ["-o", str(tmp_path / "x"), *args])
    assert result.exit_code == 2, result.output


@pytest.mark.parametrize(
    "args, flag",
    [(["--dt", "1.5"], "--dt"), (["--shorten-range", "0.9", "0.1"], "--shorten-range"), (["--tau", "0.1"], "--dt")],
)
def test_cli_option_error_is_one_line_naming_the_flag(tmp_path, capsys, args, flag):
    from cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["simulate", "-o", str(tmp_path / "x"), "--no-progress", *args])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"huron-data: error: {flag}: "), err
    assert "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_a_table_and_sidecar_of_two_runs_are_refused(tmp_path):
    """The sidecar names its table (size and checksum): a table of another run beside it is not read."""
    a, b = tmp_path / "a", tmp_path / "b"
    write_simulation(a, generate_scenarios(n_scenarios=2, steps=20, seed=7), SimulateOptions(n_scenarios=2, steps=20))
    write_simulation(b, generate_scenarios(n_scenarios=2, steps=20, seed=8), SimulateOptions(n_scenarios=2, steps=20))
    (a / "social_force.parquet").write_bytes((b / "social_force.parquet").read_bytes())
    with pytest.raises(DatasetError, match=r"social_force.parquet is not the table .*social_force.json describes"):
        load_simulation(a)
