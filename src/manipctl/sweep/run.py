"""Running a sweep into a folder: the chunks (resumable), dask, the final table, summary
and report; and the checks of a folder being resumed."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..io.readers import read_json
from ..io.writers import write_json
from ..scenarios import ScenarioError
from .report import _report, summarize, sweep_figures
from .runs import (
    run_chunk,
)
from .spec import (
    SweepSpec,
    design,
)
from .tables import _read_table, _write_table, table_ext


def run_sweep(spec: SweepSpec, out, dask: str | None = None, progress=None, checked: bool = False) -> dict:
    """Run (or finish) a sweep into ``out``; returns the summary. ``checked``: the
    caller has run :func:`check_resume` already (the CLI, before its progress bar)."""
    if not checked:
        check_resume(spec, out, dask)  # before any work
    out = Path(out)
    chunks_dir = out / "chunks"
    chunks_dir.mkdir(parents=True, exist_ok=True)
    rows = design(spec)
    fp = spec.fingerprint()
    meta = out / "design.json"
    if not meta.is_file():
        write_json(meta, {"fingerprint": fp, "spec": spec.source, "runs": len(rows)})
    ext = table_ext()
    size = spec.chunk_size
    chunks = [rows[i : i + size] for i in range(0, len(rows), size)]
    todo = [i for i in range(len(chunks)) if not (chunks_dir / f"chunk-{i:05d}{ext}").is_file()]
    done_runs = (len(chunks) - len(todo)) * size

    def finish(i, result):
        _write_table(result, chunks_dir / f"chunk-{i:05d}{ext}")
        if progress is not None:
            progress(len(result), len(rows))

    if progress is not None:
        progress(min(done_runs, len(rows)), len(rows))
    if dask:
        from distributed import Client, LocalCluster, as_completed

        cluster = (
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True)
            if dask == "local"
            else None
        )
        try:
            client = Client(cluster if cluster is not None else dask, timeout=5)
        except Exception as exc:  # noqa: BLE001 (what answers may not speak dask's protocol)
            if cluster is not None:
                cluster.close()
                raise
            raise InputError(f"--dask: {dask!r} answers but is not a dask scheduler "
                             f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None  # fmt: skip
        try:
            futures = {client.submit(run_chunk, spec, chunks[i], pure=False): i for i in todo}
            for fut in as_completed(futures):
                finish(futures[fut], fut.result())
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        for i in todo:
            finish(i, run_chunk(spec, chunks[i]))
    table = []
    for i in range(len(chunks)):
        table += _read_table(chunks_dir / f"chunk-{i:05d}{ext}")
    table.sort(key=lambda r: r["run"])
    _write_table(table, out / f"runs{ext}")
    summary = summarize(spec, table)
    write_json(out / "summary.json", summary)
    figs = sweep_figures(spec, table, out)
    _report(spec, summary, figs, out)
    return summary


def check_resume(spec: SweepSpec, out, dask: str | None = None) -> None:
    """What ``run_sweep(spec, out, dask)`` reads before it runs, checked: a ``dask``
    scheduler address that answers, and in a folder being resumed, its design (the
    same sweep) and every chunk written so far (readable tables). Each problem is
    one InputError line naming the file."""
    if dask and dask != "local":
        _check_scheduler(dask)
    out = Path(out)
    meta = out / "design.json"
    if not meta.is_file():
        return
    old = read_json(meta, "a sweep's design")
    if not isinstance(old, dict) or not isinstance(old.get("fingerprint"), str):
        raise ScenarioError(f"{meta}: fingerprint: missing; expected the design of a sweep "
                            "(not a sweep folder, or damaged: use a new folder)")  # fmt: skip
    if old["fingerprint"] != spec.fingerprint():
        raise ScenarioError(
            f"--out: {out} holds another sweep (fingerprint {old['fingerprint']}); use a new folder"
        )
    chunks = out / "chunks"
    if chunks.is_dir():
        for f in sorted(chunks.glob("chunk-*")):
            if f.name.endswith(".tmp"):
                continue
            _read_table(f)


def _check_scheduler(address: str, timeout: float = 5.0) -> None:
    """``--dask ADDRESS`` (``tcp://host:port`` or ``host:port``) parsed and reached
    within ``timeout`` s before any work: a malformed address or a refused or
    silent port is one InputError line naming it."""
    import socket
    from urllib.parse import urlsplit

    text = address if "://" in address else f"tcp://{address}"
    try:
        parts = urlsplit(text)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        raise InputError(f"--dask: {address!r} is not an address ({exc}); expected "
                         "tcp://HOST:PORT or local") from None  # fmt: skip
    if parts.scheme not in ("tcp", "tls") or not host or port is None or parts.path not in ("", "/"):
        raise InputError(f"--dask: {address!r} is not an address; expected tcp://HOST:PORT or local")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except TimeoutError:
        raise InputError(f"--dask: no answer from {host}:{port} within {timeout:g} s "
                         "(is a dask scheduler running there?)") from None  # fmt: skip
    except OSError as exc:
        raise InputError(f"--dask: cannot connect to {host}:{port}: {exc.strerror or exc} "
                         "(is a dask scheduler running there?)") from None  # fmt: skip


