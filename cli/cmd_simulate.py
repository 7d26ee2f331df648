"""``huron-data simulate``: generate the SACSoN social force dataset (robot + pedestrian scenarios)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

if TYPE_CHECKING:
    from huron_data.sim.simulate import SimulateReport

# stage option fields whose flag is not their name
OPTION_FLAGS = {
    "n_scenarios": "--scenarios",
    "robot_radius_circle": "--robot-radius",
    "ped_radius_circle": "--ped-radius",
}


_POS = click.FloatRange(min=0.0, min_open=True)


@click.command("simulate")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False), help="Output directory.")
@click.option(
    "--scenarios", type=click.IntRange(1, 2**31 - 1), default=10000, show_default=True, help="Number of scenarios."
)
@click.option("--steps", type=click.IntRange(1, 32767), default=80, show_default=True, help="Time steps per scenario.")
@click.option(
    "--dt", type=_POS, default=1.0 / 3.0, show_default="0.3333", help="Step length in seconds (below 2 * tau)."
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the numpy Generator.")
@click.option("--robot-speed", type=_POS, default=0.3, show_default=True, help="Robot nominal speed, m/s.")
@click.option("--ped-speed", type=_POS, default=0.8, show_default=True, help="Pedestrian nominal speed, m/s.")
@click.option("--robot-radius", type=_POS, default=2.0, show_default=True, help="Radius of the robot's circle, m.")
@click.option("--ped-radius", type=_POS, default=5.3, show_default=True, help="Radius of the pedestrian's circle, m.")
@click.option(
    "--shorten-range",
    type=(float, float),
    default=(0.3, 1.0),
    show_default=True,
    help="Robot goal moved to start + f * (goal - start), f ~ U(LOW, HIGH).",
)
@click.option(
    "--shorten-fraction",
    type=click.FloatRange(0.0, 1.0),
    default=1.0,
    show_default=True,
    help="Share of scenarios whose robot goal is shortened.",
)
@click.option("--tau", type=_POS, default=0.5, show_default=True, help="Relaxation time, s.")
@click.option(
    "--v0", type=click.FloatRange(min=0.0), default=2.1, show_default=True, help="Agent potential strength, m^2/s^2."
)
@click.option("--sigma", type=_POS, default=0.3, show_default=True, help="Agent potential range, m.")
@click.option(
    "--batch-size", type=click.IntRange(1), default=2000, show_default=True, help="Scenarios simulated at once."
)
@click.option("--no-progress", is_flag=True, help="Do not show a progress bar.")
def command(
    out_dir,
    scenarios,
    steps,
    dt,
    seed,
    robot_speed,
    ped_speed,
    robot_radius,
    ped_radius,
    shorten_range,
    shorten_fraction,
    tau,
    v0,
    sigma,
    batch_size,
    no_progress,
):
    """Simulate robot-pedestrian scenarios with the social force model (SACSoN appendix).

    Writes OUT/social_force.parquet, OUT/social_force.json and OUT/social_force_examples.png.
    """
    from huron_data.sim.simulate import SimulateOptions, run_simulate
    from huron_data.sim.social_force import SocialForceParams

    options = SimulateOptions(
        n_scenarios=scenarios,
        steps=steps,
        dt=dt,
        seed=seed,
        robot_speed=robot_speed,
        ped_speed=ped_speed,
        robot_radius_circle=robot_radius,
        ped_radius_circle=ped_radius,
        shorten_range=shorten_range,
        shorten_fraction=shorten_fraction,
        force=SocialForceParams(tau=tau, v0=v0, sigma=sigma),
        batch_size=batch_size,
    )
    echo_report(run_simulate(out_dir, options, progress=not no_progress))


def echo_report(report: SimulateReport) -> None:
    """The one summary line of a simulation."""
    s = report.summary
    d = s["min_distance_m"]
    click.echo(
        f"simulated {s['scenarios']} scenarios x {s['steps']} steps: {s['rows']} rows in {report.dataset}; "
        f"min robot-pedestrian distance [m] min {d['min']:.3f} / median {d['median']:.3f} / max {d['max']:.3f}; "
        f"{report.seconds:.2f} s"
    )
