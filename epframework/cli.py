"""The ``ep`` command line: ``ep run``, ``ep show``, ``ep plugins``, ``ep schema``."""
from __future__ import annotations

import json
import math
import re
import signal
import sys
import time

import click

from . import __version__
from .errors import EPError, Interrupted


def _fail(e: Exception, debug: bool) -> None:
    if debug:
        raise e
    click.echo(f"error: {e}", err=True)
    sys.exit(2)


class _Progress:
    """A tqdm bar on a terminal; a plain line every ``every_s`` seconds otherwise (logs)."""

    def __init__(self, total: int, transient: float, every_s: float, bar: bool | None = None,
                 counter: str = "measured", unit: str = "aval", events: str = "avalanches"):
        self.total, self.transient, self.every_s = total, transient, every_s
        self.events = events  # what the driver's events are: avalanches, or segments of a time-driven run
        self.counter = counter  # the counter that goes up to total (the driver's config may name another one)
        self.tty = sys.stderr.isatty() if bar is None else bar  # a Jupyter cell shows tqdm's text bar too
        self.bar = None
        self.last = time.monotonic()
        self.t0 = self.last
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit=unit, dynamic_ncols=True, file=sys.stderr)

    def __call__(self, sim) -> None:
        c = sim.state.counters
        if self.counter != "measured":
            self._count(c, int(c.get(self.counter, 0)))
            return
        measured = int(c["measured"])
        if self.bar is not None:
            if measured == 0:
                if c["avalanches"] % 64 == 0:
                    self.bar.set_description(f"transient strain {c['strain']:.2f}/{self.transient:g}")
            else:
                self.bar.set_description("steady")
                self.bar.update(measured - self.bar.n)
            return
        now = time.monotonic()
        if now - self.last >= self.every_s:
            self.last = now
            phase = sim.phase()  # what the driver's transient waits for
            rate = c["avalanches"] / max(now - self.t0, 1e-9)
            click.echo(f"[ep] {phase}: {measured}/{self.total} measured, {int(c['avalanches'])} {self.events}, "
                       f"{rate:.0f}/s", err=True)

    def _count(self, c, done: int) -> None:
        """Progress of a driver that counts something else than measured events (``progress_counter``)."""
        if self.bar is not None:
            self.bar.update(done - self.bar.n)
            return
        now = time.monotonic()
        if now - self.last >= self.every_s:
            self.last = now
            click.echo(f"[ep] {done}/{self.total} {self.counter}, {int(c['avalanches'])} {self.events}", err=True)

    def heartbeat(self, sim, avalanche: int, seconds: float) -> None:
        """Called from the run's watcher thread while one avalanche lasts long (a runaway one shows), with
        its events (or steps) and active sites where the scheme tells them (the exact scheme, and the Euler
        scheme in a long time-driven segment, at their pauses)."""
        p = getattr(sim, "avalanche_progress", None)
        how = f": {p[0]} {p[2] if len(p) > 2 else 'events'} so far, {p[1]} sites active" if p is not None else ""
        msg = f"[ep] {self.events[:-1]} {avalanche} still running after {seconds:.0f} s{how}"
        if self.bar is not None:
            self.bar.write(msg, file=sys.stderr)
        else:
            click.echo(msg, err=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", "-V", prog_name="ep", message="%(prog)s (epframework) %(version)s")
@click.option("--debug", is_flag=True, help="show tracebacks")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """The epframework command line: elastoplastic models from plugins and scene files."""
    ctx.obj = {"debug": debug}


@main.command()
@click.argument("scene_path", metavar="SCENE.yaml", required=False)
@click.option("--set", "overrides", multiple=True, metavar="dotted.key=VALUE", help="override a scene value (YAML)")
@click.option("--output", "-o", default=None, help="output file (default: the scene's output.path)")
@click.option("--force", is_flag=True, help="overwrite an existing output file")
@click.option("--resume", "resume_path", default=None, metavar="RUN.h5",
              help="continue the run in RUN.h5 from its last checkpoint (its stored scene; no SCENE.yaml)")
@click.option("--extend-to", "extend_to", type=int, default=None, metavar="N",
              help="with --resume: measure N avalanches in all, more than the run's driver.avalanches (a "
                   "complete run goes on from its end, as if it had asked for N)")
@click.option("--checkpoint-every", "checkpoint_every", type=float, default=None, metavar="SECONDS",
              help="wall-clock seconds between checkpoints (output.checkpoint_every_s; 0: off)")
@click.option("--checkpoint-every-avalanches", "checkpoint_every_aval", type=int, default=None, metavar="N",
              help="avalanches between checkpoints (output.checkpoint_every_avalanches; 0: off)")
@click.option("--quiet", "-q", is_flag=True, help="no progress")
@click.pass_context
def run(ctx: click.Context, scene_path: str | None, overrides: tuple[str, ...], output: str | None, force: bool,
        resume_path: str | None, extend_to: int | None, checkpoint_every: float | None, checkpoint_every_aval: int | None,
        quiet: bool) -> None:
    """Run the scene SCENE.yaml and write an HDF5 file, or continue one with --resume RUN.h5.

    Exit status: 0 done; 2 error (one line on stderr; --debug for a traceback); 130 / 143 stopped by
    SIGINT / SIGTERM after writing a checkpoint (continue with --resume); 1 internal error.
    """
    debug = ctx.obj["debug"]
    sim = None
    prog = None
    try:
        from .simulation import Simulation, resume_run

        if checkpoint_every is not None and not (0 <= checkpoint_every < math.inf):
            raise EPError(f"--checkpoint-every: must be a finite number of seconds ≥ 0 (0 turns timed "
                          f"checkpoints off), got {checkpoint_every}")
        if checkpoint_every_aval is not None and checkpoint_every_aval < 0:
            raise EPError(f"--checkpoint-every-avalanches: must be ≥ 0, got {checkpoint_every_aval}")
        kw: dict = dict(checkpoint_every_s=checkpoint_every, checkpoint_every_avalanches=checkpoint_every_aval)
        if extend_to is not None and resume_path is None:
            raise EPError("--extend-to N lengthens a stored run: give it with --resume RUN.h5")
        if resume_path is not None:
            if scene_path or overrides or output or force:
                raise EPError("--resume RUN.h5 continues the stored scene in place: "
                              "give no SCENE.yaml, --set, --output or --force with it")
            from .simulation import stored_scene
            from .storage import read_run_checked

            with read_run_checked(resume_path) as f:
                scene = stored_scene(resume_path, f.attrs["scene"])
            shown = scene
            if extend_to is not None:
                from .simulation import extended_scene

                shown = extended_scene(resume_path, scene, extend_to)  # refused here, before the run is opened
            prog = None if quiet else _progress_for(shown)
            sim = resume_run(resume_path, progress=prog, heartbeat=prog.heartbeat if prog else None, scene=scene,
                             extend_to=extend_to, **kw)
            if sim is None:
                click.echo(f"{resume_path}: the run is complete; nothing to resume", err=True)
                return
            path = resume_path
        else:
            if scene_path is None:
                raise EPError("ep run: give a SCENE.yaml (or --resume RUN.h5)")
            from .config import load_scene

            # stored in the scene, so that a resumed run keeps the same intervals
            extra: dict = {}
            if checkpoint_every is not None:
                extra["output.checkpoint_every_s"] = float(checkpoint_every)
            if checkpoint_every_aval is not None:
                extra["output.checkpoint_every_avalanches"] = int(checkpoint_every_aval)
            scene = load_scene(scene_path, overrides, values=extra)
            sim = Simulation(scene)
            prog = None if quiet else _progress_for(scene)
            path = sim.run(output=output, force=force, progress=prog, heartbeat=prog.heartbeat if prog else None)
        if prog is not None:
            prog.close()
            prog = None
        c = sim.state.counters
        what = "steps" if sim.ctx.numerics.scheme == "euler" else "events"  # the exact schemes count events
        events = "segments" if getattr(sim.driver, "timed", False) else "avalanches"  # a time-driven run's events
        click.echo(f"wrote {path}: {int(c['measured'])} measured of {int(c['avalanches'])} {events}, "
                   f"{int(c['steps'])} {what}, {sim.wall_s:.1f} s", err=True)
    except Interrupted as e:
        if prog is not None:
            prog.close()
        click.echo(f"stopped: {e}", err=True)
        sys.exit(128 + e.signum)
    except KeyboardInterrupt:
        if prog is not None:
            prog.close()
        w = getattr(sim, "writer", None)
        kept = (f"; {w.path} holds the checkpoint at avalanche {w.published_avalanches}: "
                f"continue with: ep run --resume {w.path}" if w is not None and w.published_avalanches is not None else "")
        click.echo(f"stopped at once (second signal){kept}", err=True)
        sys.exit(130)
    except EPError as e:
        if prog is not None:
            prog.close()
        _fail(e, debug)
    except Exception as e:  # a bug, not a user error: one line unless --debug
        if debug:
            raise
        click.echo(f"error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); "
                   "rerun with ep --debug run ... for the traceback", err=True)
        sys.exit(1)


def _progress_for(scene, bar: bool | None = None) -> _Progress:
    counter = getattr(scene.driver, "progress_counter", "measured")  # a driver's config may count e.g. cycles
    try:
        from .registry import get_registry

        timed = bool(getattr(get_registry().get("driver", scene.driver.name), "timed", False))
    except Exception:  # noqa: BLE001 - a driver the registry does not know: its events are avalanches
        timed = False
    events = "segments" if timed else "avalanches"
    return _Progress(scene.driver.avalanches, getattr(scene.driver, "transient_strain", math.nan),
                     scene.output.progress_every_s, bar=bar, counter=counter,
                     unit=("seg" if timed else "aval") if counter == "measured" else counter, events=events)


@main.command()
@click.argument("run_path", metavar="RUN.h5")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
@click.pass_context
def show(ctx: click.Context, run_path: str, as_json: bool) -> None:
    """Summarize a run file: scene, versions, observables with error bars, timing."""
    try:
        from .report import summarize_run

        info = summarize_run(run_path)
    except EPError as e:
        _fail(e, ctx.obj["debug"])
        return
    if as_json:
        click.echo(json.dumps(info, allow_nan=True))
        return
    from .report import format_summary

    try:
        text = format_summary(info)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:  # a crafted scene or summary
        _fail(EPError(f"{run_path}: malformed run file ({type(e).__name__}: {' '.join(str(e).split())})"),
              ctx.obj["debug"])
        return
    click.echo(text)


@main.command()
@click.argument("sweep_path", metavar="SWEEP.yaml")
@click.option("--jobs", "-j", type=click.IntRange(min=1), default=None,
              help="worker processes of a local Dask cluster (default: the sweep's jobs; 1: no Dask)")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="use the running Dask scheduler at ADDRESS (tcp://host:port, or a --scheduler-file JSON)")
@click.option("--set", "overrides", multiple=True, metavar="dotted.key=VALUE", help="override a value of every point (YAML)")
@click.option("--dry-run", is_flag=True, help="list the points and which are done, partial or to run; run nothing")
@click.option("--list", "list_", is_flag=True, help="print one `ep run` command per point (job arrays)")
@click.option("--index", type=int, default=None, metavar="I", help="run point I only (0-based, as --list numbers them)")
@click.option("--progress-every", "progress_every", type=click.FloatRange(min=0.0), default=300.0, show_default=True,
              metavar="SECONDS", help="seconds between progress lines of each point run in this process (0: none)")
@click.pass_context
def sweep(ctx: click.Context, sweep_path: str, jobs: int | None, scheduler: str | None, overrides: tuple[str, ...],
          dry_run: bool, list_: bool, index: int | None, progress_every: float) -> None:
    """Run a sweep (a grid of overrides of one scene): finished points are skipped, interrupted ones continue.

    Exit status: 0 every point done; 1 some points failed (listed, the others ran); 2 error (one line);
    130 / 143 stopped by SIGINT / SIGTERM after checkpointing the running points (run again to continue).
    """
    debug = ctx.obj["debug"]
    echo = lambda m: click.echo(m, err=True)  # noqa: E731
    try:
        from . import sweep as sw

        if sum([dry_run, list_, index is not None]) > 1:
            raise EPError("--dry-run, --list and --index exclude each other")
        if (dry_run or list_ or index is not None) and (jobs or scheduler):
            raise EPError("--jobs/--scheduler run a whole sweep: not with --dry-run, --list or --index")
        sets = sw.parse_sets(overrides)
        if dry_run:
            click.echo("\n".join(sw.dry_run(sweep_path, sets)))
        elif list_:
            click.echo("\n".join(sw.list_commands(sweep_path, sets)))
        elif index is not None:
            sw.run_index(sweep_path, index, echo=echo, overrides=sets, progress_every_s=progress_every)
        else:
            sw.run_sweep(sweep_path, jobs=jobs, echo=echo, scheduler=scheduler, overrides=sets, debug=debug,
                         progress_every_s=progress_every)
    except Interrupted as e:  # --index: the point wrote a checkpoint
        click.echo(f"stopped: interrupted by {signal.Signals(e.signum).name} after avalanche {e.avalanches}: "
                   f"checkpoint written to {e.path}; continue with: ep sweep {sweep_path} --index {index}", err=True)
        sys.exit(128 + e.signum)
    except KeyboardInterrupt:
        click.echo("stopped at once (second signal); the last checkpoints are kept: run the same command again", err=True)
        sys.exit(130)
    except EPError as e:
        from .sweep import SweepStopped

        if isinstance(e, SweepStopped):  # its one-line summary
            click.echo(str(e), err=True)
            sys.exit(e.exit_code)
        if debug:
            raise
        click.echo(f"error: {' '.join(str(e).split())}", err=True)
        sys.exit(getattr(e, "exit_code", 2))
    except Exception as e:  # a bug, not a user error: one line unless --debug
        if debug:
            raise
        click.echo(f"error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); "
                   "rerun with ep --debug sweep ... for the traceback", err=True)
        sys.exit(1)


@main.command()
@click.argument("directory")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object (strict: null for a missing number)")
@click.option("--plot", default=None, help="write the FSS figure (PNG) here (one per series with --by: NAME_KEY=VALUE.png)")
@click.option("--theta-range", nargs=2, type=float, default=None, help="x range of the θ fit")
@click.option("--by", "by", multiple=True, metavar="KEY", help="tabulate runs that differ in the scene key KEY "
              "(e.g. kernel.kappa) as separate series; repeatable")
@click.option("--save-records", "records", default=None, metavar="DIR",
              help="also write one record per complete run file (NAME.run.json: what this table needs of it, "
              "a few hundred kB) to DIR; a directory of records tabulates like the run files")
@click.pass_context
def fss(ctx: click.Context, directory: str, as_json: bool, plot: str | None, theta_range, by: tuple[str, ...],
        records: str | None) -> None:
    """Finite-size-scaling table of a sweep directory: <x_min>, P0, P(<x_min>), θ vs N, with fits.

    Runs are pooled only when their stored scenes agree in every value but the seed and the number of
    measured avalanches; runs that differ are refused in one line naming the keys (use --by KEY). Incomplete run files are skipped with a message.
    The directory may hold run records (*.run.json, written by --save-records) instead of, or besides,
    run files: a campaign run over several sessions keeps those and drops the .h5 files.
    """
    debug = ctx.obj["debug"]
    try:
        from pathlib import Path

        from .figures import plot_sweep
        from .fss import save_records, strict_json, sweep_table

        if plot and not Path(plot).resolve().parent.is_dir():
            raise EPError(f"--plot {plot}: the directory {Path(plot).parent} does not exist")
        skipped: list[str] = []
        if records:
            if Path(records).resolve() == Path(directory).resolve():
                raise EPError(f"--save-records {records}: give another directory than the runs' own")
            for w in save_records(directory, records, skipped=[]):
                click.echo(f"[ep fss] wrote {w}", err=True)
        table = sweep_table(directory, by=by, skipped=skipped,
                            theta_range=tuple(theta_range) if theta_range else None)
        for line in skipped:
            click.echo(f"[ep fss] {line}", err=True)
        series = table["series"] if by else [{"values": {}, **table}]
        from .steady import table_warning

        for s in series:
            warning = table_warning(s)
            if warning:
                click.echo(f"[ep fss] {warning}", err=True)
        if plot:
            for s in series:
                out, title = plot, directory
                if by:
                    tag = "_".join(f"{k}={_tag(v)}" for k, v in s["values"].items())
                    p = Path(plot)
                    out, title = str(p.with_name(f"{p.stem}_{tag}{p.suffix}")), f"{directory} ({tag})"
                plot_sweep(s, out, title=title)
                click.echo(f"[ep fss] wrote {out}", err=True)
        if as_json:
            click.echo(json.dumps(strict_json(table), allow_nan=False))
            return
        for s in series:
            if by:
                click.echo(" ".join(f"{k} = {v}" for k, v in s["values"].items()) + ":")
            _print_fss(s)
    except EPError as e:
        _fail(e, debug)
    except Exception as e:  # a bug, or a file no check foresaw: one line unless --debug
        if debug:
            raise
        click.echo(f"error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); "
                   "rerun with ep --debug fss ... for the traceback", err=True)
        sys.exit(1)


def _tag(v) -> str:
    return "x".join(map(str, v)) if isinstance(v, list) else str(v).replace("/", "-")


#: how ep fss writes the fitted quantities (their --json keys: docs/output.md, Names)
FIT_SYMBOLS = {"xmin": "⟨x_min⟩", "P_xmin": "P(⟨x_min⟩)", "xmin_P_xmin": "⟨x_min⟩·P(⟨x_min⟩)"}


def _print_fss(table) -> None:
    click.echo(f"{'shape':>14} {'seeds':>5} {'aval':>8} {'⟨x_min⟩ [μ]':>22} {'P0 [1/μ]':>20} {'P(⟨x_min⟩) [1/μ]':>20} "
               f"{'θ':>14} {'θ (window)':>34}")
    for s in table["sizes"]:
        w = s.get("theta_w_window") or [float("nan")] * 2
        click.echo(f"{'x'.join(map(str, s['shape'])):>14} {s['seeds']:>5} {s['avalanches']:>8} "
                   f"{s['xmin']:>11.4g} ± {s['xmin_err']:<8.2g} {s['P0']:>9.4g} ± {s['P0_err']:<8.2g} "
                   f"{s['P_xmin']:>9.4g} ± {s['P_xmin_err']:<8.2g} {s['theta']:>6.3f} ± {s['theta_err']:<5.2g} "
                   f"{s.get('theta_w', float('nan')):>6.3f} ± {s.get('theta_w_err', float('nan')):<5.2g} "
                   f"[{w[0]:.2g}, {w[1]:.2g}]")
    click.echo("  ±: spread of the seeds (std/√n; one seed: the run's block or Poisson error); θ: fixed window [10 ⟨x_min⟩, 0.1], NaN when "
               "fewer than 3 filled bins lie in it (small lattices: 10 ⟨x_min⟩ near 0.1 leaves none); θ (window): the "
               "widest window above the plateau that a straight line fits (seed-spread errors), NaN if none does; "
               "--json names: xmin, P0, P_xmin, theta, theta_w (docs/output.md, Names)")
    for k, f in table["fits"].items():
        click.echo(f"  {FIT_SYMBOLS.get(k, k)} ~ N^({f['exponent']:.3f} ± {f['err']:.3f})")
    av = table.get("avalanches") or {}
    if av:
        click.echo(f"  avalanches: τ = {av['tau']:.3f} ± {av['tau_err']:.3f}, d_f = {av['d_f']:.3f} ± {av['d_f_err']:.3f}; "
                   f"d·α = {av['d_alpha']:.3f} vs d − d_f(2 − τ) = {av['d_minus_df_2_minus_tau']:.3f} "
                   f"± {av['relation_err']:.3f}")


@main.command()
@click.argument("path", metavar="RUN.h5|DIR")
@click.option("--output", "-o", "out", required=True, metavar="FILE", help="the figure: FILE.png, FILE.pdf or FILE.svg")
@click.option("--dpi", type=click.IntRange(min=20), default=150, help="resolution of a PNG")
@click.pass_context
def plot(ctx: click.Context, path: str, out: str, dpi: int) -> None:
    """Draw a run file or a sweep directory.

    A run: one lettered panel per quantity its observables draw (P(x) with <x_min> marked, P(S), the x_min
    series, the stress–strain curve; the stress, strain-rate and plastic-strain series of a time-driven run).
    A sweep: the finite-size-scaling figure, the flow curve with its Herschel–Bulkley fit (a sweep over the
    strain rate), the creep curves with their arrests (over an imposed stress), or the strain rate against T.
    """
    try:
        from .plotting import plot as _plot

        for w in _plot(path, out, dpi=dpi):
            click.echo(f"[ep plot] wrote {w}", err=True)
    except EPError as e:
        _fail(e, ctx.obj["debug"])
    except Exception as e:  # a bug, or a file no check foresaw: one line unless --debug
        if ctx.obj["debug"]:
            raise
        click.echo(f"error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); "
                   "rerun with ep --debug plot ... for the traceback", err=True)
        sys.exit(1)


@main.command()
@click.argument("directory", metavar="DIR")
@click.option("--json", "as_json", is_flag=True, help="one JSON object (strict: null for a missing number)")
@click.option("--csv", "as_csv", is_flag=True, help="CSV: a header of the columns with their units, one line per row")
@click.pass_context
def table(ctx: click.Context, directory: str, as_json: bool, as_csv: bool) -> None:
    """Tabulate a sweep directory by the scene keys its runs differ in, whatever its protocol.

    Quasistatic sweeps: the finite-size-scaling quantities of ep fss per size. Time-driven sweeps: per
    point the steady stress and plastic strain rate (seeds pooled), how many seeds arrested, the mean arrest
    strain and time; a flow curve (a sweep over the strain rate) with its Herschel–Bulkley fit per series,
    a creep sweep (over the imposed stress) with its arrests, thermal rates (over the temperature) with an
    Arrhenius fit. Columns are the JSON and CSV names, with units (docs/output.md, Names). Runs of
    different protocols in one directory are refused in one line.
    """
    try:
        from . import tables

        if as_json and as_csv:
            raise EPError("--json and --csv exclude each other")
        skipped: list[str] = []
        s = tables.sweep_summary(directory, skipped=skipped)
        for line in skipped:
            click.echo(f"[ep table] {line}", err=True)
        click.echo(tables.as_json(s) if as_json else tables.as_csv(s).rstrip("\n") if as_csv else tables.as_text(s))
    except EPError as e:
        _fail(e, ctx.obj["debug"])
    except Exception as e:  # a bug, or a file no check foresaw: one line unless --debug
        if ctx.obj["debug"]:
            raise
        click.echo(f"error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); "
                   "rerun with ep --debug table ... for the traceback", err=True)
        sys.exit(1)


@main.command()
@click.pass_context
def plugins(ctx: click.Context) -> None:
    """List the registered plugins and where they come from."""
    try:
        from .registry import get_registry

        reg = get_registry()
    except EPError as e:
        _fail(e, ctx.obj["debug"])
        return
    for info in reg.infos():
        click.echo(f"{info.family:<11} {info.name:<22} {info.distribution} {info.version:<8} {first_sentence(info.cls.__doc__)}")
    for dist in sorted(reg.broken):
        click.echo(f"{'(broken)':<11} {dist:<22} failed to load: see the line above")


def first_sentence(doc: str | None) -> str:
    """The first sentence of a docstring's first paragraph, on one line (what ``ep plugins`` shows)."""
    para = " ".join((doc or "").strip().split("\n\n")[0].split())
    for m in re.finditer(r"[.!?](?=\s+[A-Z(`]|$)", para):
        word = para[: m.start()].rsplit(" ", 1)[-1].lower()
        if word not in _ABBREVIATIONS:
            return para[: m.end()]
    return para


_ABBREVIATIONS = {"e.g", "i.e", "eq", "eqs", "fig", "figs", "sec", "secs", "vs", "cf", "al", "ref", "refs"}


@main.command()
@click.pass_context
def schema(ctx: click.Context) -> None:
    """Print the JSON schema of scenes (for the plugins installed)."""
    try:
        from .config import scene_model
        from .registry import get_registry

        click.echo(json.dumps(scene_model(get_registry()).model_json_schema(), indent=2))
    except EPError as e:
        _fail(e, ctx.obj["debug"])


if __name__ == "__main__":  # pragma: no cover
    main()
