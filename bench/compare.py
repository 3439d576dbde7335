"""Tables for the side-by-side benchmarks (standard library only).

  compare.py learner RUST_BENCHER_OUTPUT TORCH_JSONL
      RUST_BENCHER_OUTPUT: `cargo bench -p elites-common --bench learner --
      --output-format bencher` output, lines like
        test learner/critic_step/point_maze ... bench:       12,345 ns/iter (+/- 67)
      TORCH_JSONL: bench/learner/td3_torch.py output.
      Prints case, step, elites us, torch us, torch/elites.

  compare.py pga --final-xy DB --occupancy DB --qdax QDAX_JSONL
      DB: elites run databases (SQLite); per-generation wall times from
      `SELECT generation, duration_ms FROM generations ORDER BY generation`, generation 0
      (the initial population, no training) skipped. QDAX_JSONL:
      bench/generation/qdax_pga.py output.
      Prints median/mean ms per generation and qdax/elites for final-xy.

  compare.py env_steps --pairs ant=Ant-v5,walker2d_uni=Walker2d-v5 \
          --round ELITES_OUTPUT GYM_OUTPUT [--round ELITES_OUTPUT GYM_OUTPUT ...]
      ELITES_OUTPUT: `cargo bench -p elites-common --bench env_steps` output, GYM_OUTPUT:
      bench/env_steps/gymnasium_steps.py output, both with lines like
        RESULT env_steps env=Ant-v5 variant=sample steps=... steps_per_second=... resets=...
      (the elites lines have no variant). Prints steps/s per side and elites/gymnasium
      per pair, variant and round, then the same over all rounds (total steps / total
      seconds).
"""

import argparse
import json
import re
import sqlite3
import statistics
import sys

BENCHER_LINE = re.compile(
    r"^test\s+(?P<name>\S+)\s+\.\.\.\s+bench:\s+(?P<ns>[\d,]+(?:\.\d+)?)\s+ns/iter"
    r"(?:\s+\(\+/-\s+(?P<dev>[\d,]+(?:\.\d+)?)\))?"
)


def parse_bencher(text):
    """{(step, case): (ns, dev_ns)} from `learner/<step>/<case>` bencher lines."""
    out = {}
    for line in text.splitlines():
        m = BENCHER_LINE.match(line.strip())
        if not m:
            continue
        parts = m.group("name").split("/")
        if len(parts) != 3 or parts[0] != "learner":
            continue
        ns = float(m.group("ns").replace(",", ""))
        dev = float(m.group("dev").replace(",", "")) if m.group("dev") else None
        out[(parts[1], parts[2])] = (ns, dev)
    return out


def parse_jsonl(text):
    rows = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{"):
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    return rows


def fmt(x, digits=1):
    return "-" if x is None else f"{x:,.{digits}f}"


def print_table(header, rows):
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows)]
    line = lambda cells: "  ".join(str(c).rjust(w) if i else str(c).ljust(w) for i, (c, w) in enumerate(zip(cells, widths)))
    print(line(header))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print(line(r))


def learner(args):
    rust = parse_bencher(open(args.rust).read())
    torch_rows = [r for r in parse_jsonl(open(args.torch).read()) if "us_per_step" in r]
    torch = {}
    for r in torch_rows:
        key = (r["step"], r["case"])
        # With --adam all, keep the fastest Adam implementation.
        if key not in torch or r["us_per_step"] < torch[key]["us_per_step"]:
            torch[key] = r
    order = [(s, c) for c in ("point_maze", "ant") for s in ("critic_step", "pg_step")]
    keys = order + sorted((set(rust) | set(torch)) - set(order), key=lambda k: (k[1] != "point_maze", k[1], k[0]))
    rows = []
    for step, case in keys:
        if (step, case) not in rust and (step, case) not in torch:
            continue
        r_us = rust[(step, case)][0] / 1000 if (step, case) in rust else None
        t = torch.get((step, case))
        t_us = t["us_per_step"] if t else None
        ratio = f"{t_us / r_us:.2f}" if r_us and t_us else "-"
        rows.append((case, step, fmt(r_us), fmt(t_us), ratio))
    threads = sorted({r["threads"] for r in torch.values()})
    print(f"# learner steps, batch 256, fp32; torch threads: {','.join(map(str, threads)) or '-'}")
    print_table(("case", "step", "elites us", "torch us", "torch/elites"), rows)
    if any(r.get("target_update") for r in torch.values()):
        print("# torch critic_step includes the soft update of both target critics (--no-target-update: without)")
    if not rust:
        print("# no learner/<step>/<case> bencher lines in the Rust output", file=sys.stderr)
    return 0


def generation_times(db):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        rows = con.execute("SELECT generation, duration_ms FROM generations ORDER BY generation").fetchall()
        last = con.execute(
            "SELECT coverage, max_fitness FROM generations ORDER BY generation DESC LIMIT 1"
        ).fetchone()
    finally:
        con.close()
    ms = [float(d) for g, d in rows if g != 0]
    if not ms:
        raise SystemExit(f"{db}: no generation after 0")
    return summary(ms, last[0] if last else None, last[1] if last else None)


def summary(ms, coverage, max_fitness):
    return {
        "ms": ms,
        "median_ms": statistics.median(ms),
        "mean_ms": statistics.fmean(ms),
        "generations": len(ms),
        "coverage": coverage,
        "max_fitness": max_fitness,
    }


def qdax_times(path):
    rows = [r for r in parse_jsonl(open(path).read()) if "seconds_per_generation_median" in r]
    if not rows:
        raise SystemExit(f"{path}: no QDax timing line")
    q = rows[-1]
    if "seconds" in q:
        ms = [t * 1000 for t in q["seconds"]]
        return summary(ms, q.get("coverage"), q.get("max_fitness"))
    # Older output: only the summary statistics.
    return {
        "ms": None,
        "median_ms": q["seconds_per_generation_median"] * 1000,
        "mean_ms": q["mean"] * 1000,
        "generations": q["generations"],
        "coverage": q.get("coverage"),
        "max_fitness": q.get("max_fitness"),
    }


def pooled(runs):
    """Median and mean over every generation of several runs (None if one lacks them)."""
    if any(r["ms"] is None for r in runs):
        return None
    ms = [t for r in runs for t in r["ms"]]
    return {"median_ms": statistics.median(ms), "mean_ms": statistics.fmean(ms)}


def pga(args):
    final_xy = [generation_times(db) for db in args.final_xy]
    occupancy = [generation_times(db) for db in args.occupancy or []]
    qdax = [qdax_times(path) for path in args.qdax]
    rows = []
    named = [(f"elites final_xy #{i + 1}", r) for i, r in enumerate(final_xy)]
    named += [(f"elites occupancy_l1 #{i + 1}", r) for i, r in enumerate(occupancy)]
    named += [(f"qdax final_xy #{i + 1}", r) for i, r in enumerate(qdax)]
    for name, r in named:
        rows.append(
            (
                name,
                fmt(r["median_ms"]),
                fmt(r["mean_ms"]),
                r["generations"],
                fmt(r["coverage"], 1),
                fmt(r["max_fitness"], 2),
            )
        )
    print("# PGA-MAP-Elites on PointMaze, one core; ms per generation (generation 0 / compile excluded)")
    print("# rounds alternate elites and QDax, so that drift of the machine reaches both alike")
    print_table(("run", "median ms", "mean ms", "gens", "coverage %", "max fitness"), rows)
    for i, (e, q) in enumerate(zip(final_xy, qdax)):
        print(f"round {i + 1}: qdax/elites (final_xy, median) {q['median_ms'] / e['median_ms']:.2f}")
    pe, pq = pooled(final_xy), pooled(qdax)
    if pe and pq:
        print(f"qdax/elites (final_xy, median over all rounds' generations): "
              f"{pq['median_ms'] / pe['median_ms']:.2f}")
        print(f"qdax/elites (final_xy, mean over all rounds' generations):   "
              f"{pq['mean_ms'] / pe['mean_ms']:.2f}")
    if occupancy:
        po = pooled(occupancy)
        if po and pe:
            print(f"elites occupancy_l1/final_xy (median): {po['median_ms'] / pe['median_ms']:.2f}")
    return 0


def parse_results(text, name):
    """[{key: value}] of the `RESULT <name> key=value ...` lines."""
    rows = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) < 2 or parts[0] != "RESULT" or parts[1] != name:
            continue
        rows.append(dict(p.split("=", 1) for p in parts[2:] if "=" in p))
    return rows


def env_steps(args):
    pairs = []
    for item in args.pairs.split(","):
        if item.strip():
            ours, _, theirs = item.strip().partition("=")
            if not theirs:
                raise SystemExit(f"--pairs: {item!r} is not ELITES_ENV=GYM_ENV")
            pairs.append((ours, theirs))
    rounds = []
    for elites_path, gym_path in args.round:
        ours = {r["env"]: r for r in parse_results(open(elites_path).read(), "env_steps")}
        theirs = {(r["env"], r.get("variant", "-")): r for r in parse_results(open(gym_path).read(), "env_steps")}
        skipped = [line.split()[2].removeprefix("env=") for line in open(elites_path).read().splitlines() if line.startswith("SKIP env_steps")]
        rounds.append((ours, theirs, skipped))
    variants = sorted({v for _, theirs, _ in rounds for (_, v) in theirs}, key=lambda v: (v != "sample", v))
    rate = lambda r: float(r["steps_per_second"]) if r else None
    rows = []
    totals = {}
    for i, (ours, theirs, _) in enumerate(rounds):
        for e, g in pairs:
            for v in variants:
                o, t = ours.get(e), theirs.get((g, v))
                if o is None and t is None:
                    continue
                ratio = f"{rate(o) / rate(t):.2f}" if o and t else "-"
                rows.append((str(i + 1), f"{e} / {g}", v, fmt(rate(o), 0), fmt(rate(t), 0), ratio))
                acc = totals.setdefault((e, g, v), [0, 0.0, 0, 0.0])
                if o:
                    acc[0] += int(o["steps"])
                    acc[1] += float(o["seconds"])
                if t:
                    acc[2] += int(t["steps"])
                    acc[3] += float(t["seconds"])
    if len(rounds) > 1:
        for (e, g, v), (os_, osec, ts, tsec) in totals.items():
            o = os_ / osec if osec else None
            t = ts / tsec if tsec else None
            ratio = f"{o / t:.2f}" if o and t else "-"
            rows.append(("all", f"{e} / {g}", v, fmt(o, 0), fmt(t, 0), ratio))
    print("# environment steps per second, one thread on one core (taskset -c 0), random actions, resets included")
    print("# variant: the Gymnasium loop (sample: env.action_space.sample() per step; pregenerated: numpy block);")
    print("# the elites side always cycles through a pre-generated block")
    print_table(("round", "elites / gymnasium", "variant", "elites steps/s", "gymnasium steps/s", "elites/gym"), rows)
    for name in sorted({s for _, _, skipped in rounds for s in skipped}):
        print(f"# elites {name}: not in the registry (skipped)")
    return 0


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("learner")
    p.add_argument("rust")
    p.add_argument("torch")
    p.set_defaults(fn=learner)
    p = sub.add_parser("pga")
    p.add_argument("--final-xy", required=True, action="append", help="elites run database (repeatable)")
    p.add_argument("--occupancy", action="append", help="elites run database (repeatable)")
    p.add_argument("--qdax", required=True, action="append", help="qdax_pga.py output (repeatable)")
    p.set_defaults(fn=pga)
    p = sub.add_parser("env_steps")
    p.add_argument("--pairs", default="ant=Ant-v5,walker2d_uni=Walker2d-v5", help="ELITES_ENV=GYM_ENV,...")
    p.add_argument("--round", required=True, action="append", nargs=2, metavar=("ELITES_OUTPUT", "GYM_OUTPUT"))
    p.set_defaults(fn=env_steps)
    args = parser.parse_args()
    sys.exit(args.fn(args))


if __name__ == "__main__":
    main()
