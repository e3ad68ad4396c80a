"""``quadadapt sweep SWEEP.yaml``: a campaign of flights, batched on ``mujoco.batch``.

A sweep file names a base scenario, overrides applied to every flight, and what varies: a grid
(every combination) and/or random draws from a generator seeded in the file. Each flight is a
complete scenario, validated like any other. Flights are flown in chunks of ``chunk_size``, one
:class:`~quadadapt.sim.batch.BatchFlight` per chunk, locally or as tasks on a Dask cluster; the
results are the same either way. Output folder::

    results.csv               one row per flight: its parameters and summary numbers
    flights/NNNNN/summary.json, scenario.yaml   per flight (feeds ``quadadapt compare``); with
                              ``--full-logs`` a complete run folder
    sweep.json                status (complete or interrupted), wall time, throughput, and the
                              engine's batch throughput

The folder is written whole and renamed into place, replacing an earlier sweep folder (one with
quadadapt's marker, :mod:`quadadapt.results.outputs`); any other existing folder is refused before
anything flies.

Memory stays bounded: a chunk keeps only the log columns its summaries need; a flight's full
log comes from flying its ``scenario.yaml`` alone (``--full-logs``), which gives the same numbers.
"""

from __future__ import annotations

import contextlib
import csv
import json
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import mujoco
import mujoco.batch
import numpy as np
import yaml

from quadadapt.config.sweepfile import DISTRIBUTIONS, RANDOM_KEYS, SWEEP_KEYS, is_sweep_file, load_sweep  # noqa: F401
from quadadapt.errors import ScenarioError
from quadadapt.plant.engine import profiler_off
from quadadapt.results.outputs import building_folder, keep_earlier, mark_folder
from quadadapt.config import Scenario, dump_scenario, parse_scenario, to_plain


class Sweep:
    """A parsed sweep: the flights' raw scenarios (each already validated) and their varied
    parameters. The file's parsing, bounds and expansion live in :mod:`quadadapt.config`."""

    def __init__(self, path: str | Path) -> None:
        expanded = load_sweep(path)
        self.path = Path(path)
        self.name = expanded.name
        self.chunk_size = expanded.file.chunk_size
        self.threads = expanded.file.threads
        self.flights: list[dict] = expanded.flights  # raw, as sent to a chunk (plain data for Dask)
        self.scenarios: list[Scenario] = expanded.scenarios  # the same flights, parsed and validated
        self.parameters: list[dict] = expanded.parameters

    def chunks(self) -> list[list[int]]:
        ids = list(range(len(self.flights)))
        return [ids[i : i + self.chunk_size] for i in range(0, len(ids), self.chunk_size)]

    def check_batchable(self) -> None:
        """The rules a batch applies when it is built (one value per batch for the shared
        settings; no products of inertia or CoM offsets), checked without flying, so that
        ``validate`` accepts exactly the sweeps that ``sweep`` flies."""
        from quadadapt.sim.batch import check_batchable

        for ids in self.chunks():
            scenarios = [self.scenarios[i] for i in ids]
            try:
                check_batchable(scenarios)
            except ScenarioError as exc:
                raise ScenarioError(f"{self.path}: {exc}") from None
            for i, s in zip(ids, scenarios):
                if any(s.vehicle.perturbation.products_kg_m2) or any(s.vehicle.perturbation.com_offset_m):
                    raise ScenarioError(f"{self.path}: sweep: flight {i}: products of inertia and CoM offsets are not "
                                        "batched; fly it alone")


def run_chunk(flights: list[dict], threads: int = 1, measure_engine: bool = False,
              progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fly one chunk of raw scenarios as one batch; returns their summaries and counts. Runs in
    this process or on a Dask worker: it takes and returns plain data. ``measure_engine``: right
    after the chunk, in the same process and conditions, time the engine alone on a chunk of the
    same size (an eighth of the flights' steps, at least 1000) for the chunk's fraction.
    ``progress(fraction)`` (local runs only) is told how much of the chunk is flown."""
    from quadadapt.sim.batch import BatchFlight
    from quadadapt.results.summary import build_summary

    scenarios = [parse_scenario(f, source=f["name"]) for f in flights]
    start = time.perf_counter()
    flight = BatchFlight(scenarios, nthread=threads)
    n_updates = max(flight.n_updates, 1)
    results = flight.run(None if progress is None else (lambda k: progress(min(k / n_updates, 1.0))))
    wall = time.perf_counter() - start
    summaries = [build_summary(r) for r in results]
    steps = int(sum(r.physics_steps for r in results))
    out = {"summaries": summaries, "wall_s": wall, "physics_steps": steps, "path": flight.path}
    if measure_engine:
        per_flight = max(r.physics_steps for r in results)
        nstep = max(1, min(per_flight, max(1000, per_flight // 8)))
        out["engine_sim_steps_per_s"] = engine_batch_rate(flights[0], len(flights), nstep, threads)
    return out


def engine_batch_rate(flight: dict, nsim: int, nstep: int, threads: int = 1, steps_per_call: int | None = None) -> float:
    """Sim-steps per second of ``mujoco.batch`` alone on the flights' model, constant controls:
    ``nstep`` steps in one call, or in calls of ``steps_per_call`` (what any controller in the loop
    must do: one call per control period)."""
    from quadadapt.config.build import build_vehicle

    scenario = parse_scenario(flight, source=flight["name"])
    vehicle = build_vehicle(scenario)
    batch = mujoco.batch.Batch(vehicle.model, nsim, threads)
    batch.bind("ctrl")[:, vehicle.rotor_ids] = vehicle.nominal.hover_thrust_per_rotor_n
    batch.bind("qpos")[:, 2] = 1.0
    batch.bind("qpos")[:, 3] = 1.0
    with profiler_off():  # as the flights step (plant/engine.py)
        start = time.perf_counter()
        if steps_per_call is None:
            batch.step(nstep=nstep)
        else:
            for _ in range(max(1, nstep // steps_per_call)):
                batch.step(nstep=steps_per_call)
            nstep = max(1, nstep // steps_per_call) * steps_per_call
        return nsim * nstep / (time.perf_counter() - start)


def _flat(prefix: str, value: Any) -> dict[str, Any]:
    if isinstance(value, list):
        return {f"{prefix}[{i}]": v for i, v in enumerate(value)}
    return {prefix: value}


def _row(index: int, params: dict, s: dict) -> dict[str, Any]:
    row: dict[str, Any] = {"flight": index, "name": s["scenario"]}
    for key, value in params.items():
        row.update(_flat(key, value))
    row["status"] = s["status"]
    row["diverged_at_s"] = s["diverged_at_s"]
    for name in ("inertia_true_kg_m2", "inertia_final_estimate_kg_m2", "inertia_error_pct", "offline_inertia_error_pct",
                 "time_within_2pct_s"):
        for axis, v in zip("xyz", s[name]):
            row[f"{name}_{axis}"] = v
    for name in ("position_rmse_m", "rate_error_rms_rad_s", "position_error_final_m", "saturated_fraction", "max_rotor_thrust_n"):
        row[name] = s[name]
    row["not_excited"] = "".join(s["excitation"]["not_excited"])
    return row


class FlightBar:
    """Flights flown, with percentage and ETA (tqdm), on stderr and only on a terminal; a chunk
    in this process moves it as its batch flies, a chunk on Dask when it returns."""

    def __init__(self, total: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="flight", file=sys.stderr, leave=False, disable=not (enabled and sys.stderr.isatty()),
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total} flights [{elapsed}<{remaining}]",
                        desc="sweep")
        self.done = 0

    def within(self, size: int) -> Callable[[float], None]:
        def report(fraction: float) -> None:
            self.bar.update(self.done + fraction * size - self.bar.n)
        return report

    def finished(self, size: int) -> None:
        self.done += size
        self.bar.update(self.done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def check_full_logs(sweep: Sweep, full_logs: Iterable[int]) -> list[int]:
    """The ``--full-logs`` flight numbers, each checked against the sweep (before anything flies)."""
    chosen = list(dict.fromkeys(full_logs))
    for i in chosen:
        if not 0 <= i < len(sweep.flights):
            raise ScenarioError(f"--full-logs: no flight {i} (the sweep has {len(sweep.flights)}: 0 to {len(sweep.flights) - 1})")
    return chosen


def run_sweep(
    sweep: Sweep,
    out_dir: str | Path,
    *,
    client=None,
    progress: bool = True,
    measure_engine: bool = True,
    full_logs: Iterable[int] = (),
    staged: Path | None = None,
) -> dict[str, Any]:
    """Fly every flight of ``sweep``; write the output folder; return ``sweep.json``'s content.
    With a Dask ``client`` each chunk is a task (retried if its worker is lost). ``full_logs``:
    flights also flown alone into full run folders. ``staged``: the temporary folder from
    :func:`~quadadapt.results.outputs.stage_folder` (made here when not given).

    The folder is written whole (a hidden sibling renamed onto ``out_dir``), so a rerun replaces
    an earlier sweep there entirely. Interrupted (SIGINT, SIGTERM), it keeps the flights flown:
    their folders and rows, and ``sweep.json`` with ``status: interrupted``; the returned
    ``info["interrupted"]`` names the signal."""
    out = Path(out_dir)
    full_logs = check_full_logs(sweep, full_logs)
    with building_folder(out, "sweep", staged) as tmp:
        info = _fly_sweep(sweep, tmp, client, progress, measure_engine, full_logs)
    return info


def _interrupt_name(exc: BaseException) -> str:
    return getattr(exc, "signal_name", None) or "SIGINT"


def _fly_sweep(sweep: Sweep, out: Path, client, progress: bool, measure_engine: bool, full_logs: list[int]) -> dict[str, Any]:
    from quadadapt.sim.flight import Interrupted

    (out / "flights").mkdir(parents=True, exist_ok=True)
    chunks = sweep.chunks()
    total = len(sweep.flights)
    started = time.perf_counter()
    summaries: list[dict | None] = [None] * total
    bar = FlightBar(total, progress)
    scenario_yaml = ScenarioYaml()
    payloads = [[sweep.flights[i] for i in ids] for ids in chunks]
    chunk_walls, steps, fractions, engine_rates, paths = [], 0, [], [], set()
    interrupted = None
    try:
        if client is None:
            completed = ((ids, run_chunk(payload, sweep.threads, measure_engine, bar.within(len(ids))))
                         for ids, payload in zip(chunks, payloads))
        else:
            from distributed import as_completed

            futures = client.map(run_chunk, payloads, [sweep.threads] * len(payloads), [measure_engine] * len(payloads),
                                 pure=False, retries=3)
            where = {f.key: ids for f, ids in zip(futures, chunks)}
            completed = ((where[f.key], f.result()) for f in as_completed(futures))
        for ids, result in completed:
            for i, s in zip(ids, result["summaries"]):
                s = dict(s)
                s["wall_time_s"] = None  # a flight in a batch has no wall time of its own
                _write_flight(out / "flights" / f"{i:05d}", s, sweep.scenarios[i], scenario_yaml)
                summaries[i] = s
            chunk_walls.append(result["wall_s"])
            steps += result["physics_steps"]
            paths.add(result["path"])
            if "engine_sim_steps_per_s" in result:  # measured beside this chunk, on its worker
                engine_rates.append(result["engine_sim_steps_per_s"])
                fractions.append(result["physics_steps"] / result["wall_s"] / result["engine_sim_steps_per_s"])
            bar.finished(len(ids))
    except (KeyboardInterrupt, Interrupted) as exc:  # keep what is flown; the caller reports the signal
        interrupted = _interrupt_name(exc)
    finally:
        bar.close()
    flying_wall = time.perf_counter() - started

    done = [i for i, s in enumerate(summaries) if s is not None]
    rows = [_row(i, sweep.parameters[i], summaries[i]) for i in done]
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / "results.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    wall = time.perf_counter() - started

    flown = [summaries[i] for i in done]
    info: dict[str, Any] = {
        "name": sweep.name,
        "status": "complete" if interrupted is None else "interrupted",
        "flights": total,
        "chunks": len(chunks),
        "chunk_size": sweep.chunk_size,
        "wall_time_s": wall,  # from the first flight to the last file written
        "flying_wall_time_s": flying_wall,  # the chunks, with their summaries
        "flight_time_s": float(sum(chunk_walls)),  # the batches alone (on Dask: summed over workers)
        "physics_steps": steps,
        "sim_steps_per_s": steps / max(sum(chunk_walls), 1e-12),
        "statuses": {k: sum(1 for s in flown if s["status"] == k) for k in ("ok", "expectations-failed", "diverged")},
        "distributed": client is not None,
        "control_path": "/".join(sorted(paths)),
        "threads": sweep.threads,
    }
    if interrupted is not None:
        info["interrupted"] = interrupted
        info["flights_done"] = len(done)
        keep_earlier(out)  # a stopped rerun goes beside an earlier sweep folder, not over it
    if measure_engine and engine_rates:
        # Each chunk's throughput against the engine alone measured right after it, in the same
        # process (interleaved, so load changes move both); the median over the chunks.
        info["engine_sim_steps_per_s"] = float(np.median(engine_rates))
        info["fraction_of_engine_throughput"] = float(np.median(fractions))
        info["fraction_per_chunk"] = fractions
    if interrupted is None and full_logs:
        from quadadapt.results.run_folder import run_scenario

        info["full_logs"] = []
        for i in full_logs:  # each a complete run folder in place of the flight's summary folder
            summary = run_scenario(sweep.scenarios[i], out / "flights" / f"{i:05d}")
            info["full_logs"].append(i)
            if summary.get("interrupted"):
                info.update(status="interrupted", interrupted=summary["interrupted"])
                keep_earlier(out)
                break
    (out / "sweep.json").write_text(json.dumps(info, indent=2) + "\n")
    return info


class ScenarioYaml:
    """``dump_scenario`` for the many flights of one campaign, the same text at a fraction of the
    cost: a block mapping's YAML is its top-level entries' YAML one after another, and most
    sections (vehicle, rotors, sensors, ...) are the same in every flight, so each distinct
    section is dumped once (libyaml's emitter where PyYAML has it: the same text, about twice as
    fast as the pure-Python one) and the flight's text joined from those pieces. A section that
    could make PyYAML write an anchor (the same list object twice) is dumped with the whole."""

    def __init__(self) -> None:
        self._pieces: dict[tuple[str, str], str] = {}
        self._dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)

    def _dump(self, data: Any) -> str:
        return yaml.dump(data, Dumper=self._dumper, sort_keys=False)

    def text(self, scenario: Scenario) -> str:
        """The fully resolved scenario as YAML, exactly as :func:`dump_scenario` writes it."""
        plain = to_plain(scenario)
        parts = []
        for key, value in plain.items():
            piece_key = (key, repr(value))
            piece = self._pieces.get(piece_key)
            if piece is None:
                piece = self._pieces[piece_key] = self._dump({key: value})
            parts.append(piece)
        text = "".join(parts)
        if "&id" in text:  # an anchor pairs with its alias across sections: dump the whole instead
            return dump_scenario(scenario)
        return text


def _write_flight(folder: Path, summary: dict, scenario: Scenario, scenario_yaml: ScenarioYaml | None = None) -> None:
    """A flight's summary folder (a run folder without a log: quadadapt compare and view read it)."""
    folder.mkdir(exist_ok=True)
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (folder / "scenario.yaml").write_text(dump_scenario(scenario) if scenario_yaml is None else scenario_yaml.text(scenario))
    mark_folder(folder, "run")


DASK_CONNECT_TIMEOUT_S = 5.0


def dask_client(scheduler: str | None, workers: int | None):
    """A client for ``--scheduler ADDRESS`` or a local cluster of ``--workers N`` processes."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ScenarioError("sweep: Dask is not installed; pip install 'quadadapt[dask]'") from None
    if scheduler is not None:
        if not scheduler.strip():
            raise ScenarioError("--scheduler: empty address; give host:port (or tcp://host:port), or use --workers N")
        # Dask's own timeout covers connecting, not a listener that accepts and never answers:
        # connect in a daemon thread and give up on it after the same time.
        box: dict[str, Any] = {}

        def connect() -> None:
            try:
                box["client"] = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT_S)
            except BaseException as exc:  # noqa: BLE001 - reported below, in the caller's thread
                box["error"] = exc

        thread = threading.Thread(target=connect, daemon=True)
        thread.start()
        thread.join(DASK_CONNECT_TIMEOUT_S + 2.0)
        if "client" in box:
            return box["client"]
        exc = box.get("error")
        detail = "no answer" if exc is None else (str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__)
        raise ScenarioError(f"--scheduler {scheduler[:80]!r}: no Dask scheduler answered within "
                            f"{DASK_CONNECT_TIMEOUT_S:g} s ({detail})")
    if workers is None or workers < 1:
        raise ScenarioError(f"--workers: must be at least 1, got {workers}")
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    return Client(cluster)


@contextlib.contextmanager
def dask_session(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """The client of :func:`dask_client` for a ``with`` block (None when neither option is given:
    a local run), closed afterwards together with a local cluster it started."""
    if scheduler is None and workers is None:
        yield None
        return
    client = dask_client(scheduler, workers)
    try:
        yield client
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None:
            cluster.close()

