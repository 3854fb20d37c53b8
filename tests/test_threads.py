"""Results do not depend on threads: the GUI's worker and its AVL-compare thread (and any
caller's threads) run the pipeline at once, sharing the module-level caches of ``geometry`` and
``aero`` and the process-wide BLAS."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

from conftest import AIRCRAFT_DIR, REFERENCE

from aero.blas import BLAS_THREADS, blas_thread_counts
from app.pipeline import run_pipeline
from geometry.assembly import load_assembly, set_field, set_flight
from geometry.cache import clear_all


def _cases():
    """The three reference aircraft and edited variants (a wing span, a tail chord, the
    airspeed): designs that share some modules' influence blocks and flap factors."""
    base = {n: load_assembly(AIRCRAFT_DIR / f"{n}.toml") for n in REFERENCE}
    return [
        *base.values(),
        set_field(base["5seg_vtail"], "right2", "span", 0.52),
        set_field(base["3seg_twin"], "tail_l", "horizontal.chord", 0.17),
        set_flight(base["5seg_twin"], "airspeed", 17.0),
    ]


def _fingerprint(res) -> tuple:
    """Everything a user sees of one run, exactly: the JSON document (key derivatives, trim,
    modes, gains, errors, warnings) and the strip colours (cl at trim)."""
    doc = json.dumps(res.to_json(), sort_keys=True)
    cl = res.aero.strip_loads.cl.tobytes() if res.aero is not None else b""
    return doc, cl


def test_pipeline_from_four_threads_equals_single_threaded():
    cases = _cases()
    clear_all()
    single = [_fingerprint(run_pipeline(a)) for a in cases]
    assert all(json.loads(doc)["errors"] == [] for doc, _ in single)
    assert all('"Cl_p"' in doc and '"P"' in doc for doc, _ in single)  # derivatives and gains
    assert len({doc for doc, _ in single}) == len(cases)  # the edits do change the results
    order = [i % len(cases) for i in range(3 * len(cases))]
    for _ in range(2):
        clear_all()  # every thread starts cold: caches filled concurrently
        with ThreadPoolExecutor(4) as ex:
            got = list(ex.map(lambda i: _fingerprint(run_pipeline(cases[i])), order))
        for i, g in zip(order, got, strict=True):
            assert g == single[i], f"case {i} differs under threads"
    assert blas_thread_counts() and all(n == BLAS_THREADS for n in blas_thread_counts())


def test_locked_cache_lru_and_first_stored_wins():
    import threading

    from geometry.cache import LockedCache

    c = LockedCache(2, name="test")
    assert c.put("a", 1) == 1 and c.put("b", 2) == 2
    assert c.get("a") == 1  # a is now the most recent
    c.put("c", 3)  # evicts b, the least recently used
    assert c.get("b") is None and c.get("a") == 1 and c.get("c") == 3 and len(c) == 2
    assert c.put("a", 99) == 1  # an entry already stored stays: every caller sees one object
    calls = []
    barrier = threading.Barrier(4)

    def compute():
        calls.append(1)
        return object()

    def worker(out, i):
        barrier.wait()
        out[i] = c.get_or_compute("k", compute)

    got = [None] * 4
    ts = [threading.Thread(target=worker, args=(got, i)) for i in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert len(calls) >= 1 and all(g is got[0] for g in got)  # computed maybe twice, one kept
