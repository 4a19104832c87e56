"""The paper's claims tables: `claims.toml` (data) judged by the report's statistics (analysis).

    python -m study.benchmark.claims [--results results] [--out-dir results/claims]

writes, per environment the paper ran, `<out-dir>/<env>.md` (driving: §5 and appendices A–C;
platforms: §5's robot environment; polynomial: appendix D over the polynomial-4/5/6 files), and
`<out-dir>/beyond-the-paper.md`: the paper's claims applied to environments and sweeps it did not
run, never counted as reproductions. The verdicts come from `analysis.benchmark_claims` (the
report's tests: seed-blocked, corrected over the metric family), with the paper's own test (ANOVA,
Tukey HSD) beside them. Where paper-profile result files exist (`<results>/paper/<env>.csv` and its
sweeps, as `pecan-study benchmark --profile paper` writes them), their verdicts are a column beside
ours.
"""

from __future__ import annotations

import argparse
import json
import re
import tomllib
from pathlib import Path

from analysis.benchmark import analyse_benchmark
from analysis.benchmark_claims import (
    FILES,
    REF,
    RELATIONS,
    Claim,
    EnvData,
    Judge,
    Verdict,
    count,
    rule_text,
    table,
)

CLAIMS_PATH = Path(__file__).with_name("claims.toml")
SECTIONS = ("§5", "A", "B", "C", "D")
PAPER_ENVS = {
    "driving": "§5 (driving) and appendices A (Joint VAEs), B (style dimensions) and C (demonstrations)",
    "platforms": "§5's robot environment (Kuka, Panda, UR5 in robosuite)",
    "polynomial": "appendix D (polynomial styles with d = 4, 5, 6; one result file per d)",
}
POLYNOMIAL = re.compile(r"^polynomial_(\d+)$")
SWEEPS = ("style_dims", "n_demos")
FIELDS = {"id", "section", "quote", "direction", "paper", "envs", "file", "metric", "relation", "a", "b",
          "family", "beyond"}
REQUIRED = FIELDS - {"family", "beyond", "paper"}


def parse_claims(data: dict) -> list[Claim]:
    """The claims of the parsed TOML; ValueError naming the claim and the bad field."""
    from pecan.methods import METHODS

    families = {k: tuple(v) for k, v in data.get("families", {}).items()}
    for name, methods in families.items():
        for m in methods:
            if m not in METHODS:
                raise ValueError(f"families[{name!r}]: unknown method {m!r}")
    claims, seen = [], set()
    for i, raw in enumerate(data.get("claim", [])):
        where = f"claim {raw.get('id', f'#{i + 1}')!r}"
        missing = sorted(REQUIRED - set(raw))
        if missing:
            raise ValueError(f"{where}: missing field(s) {missing}")
        unknown = sorted(set(raw) - FIELDS)
        if unknown:
            raise ValueError(f"{where}: unknown field(s) {unknown}")
        if raw["id"] in seen:
            raise ValueError(f"{where}: duplicate id")
        seen.add(raw["id"])
        if raw["section"] not in SECTIONS:
            raise ValueError(f"{where}: section {raw['section']!r} is not one of {SECTIONS}")
        if raw["file"] not in FILES:
            raise ValueError(f"{where}: file {raw['file']!r} is not one of {FILES}")
        if raw["relation"] not in RELATIONS:
            raise ValueError(f"{where}: relation {raw['relation']!r} is not one of {RELATIONS}")
        envs = tuple(raw["envs"]) if isinstance(raw["envs"], list) else (raw["envs"],)
        bad_env = [e for e in envs if e not in PAPER_ENVS]
        if bad_env:
            raise ValueError(f"{where}: envs {bad_env} are not environments the paper ran ({sorted(PAPER_ENVS)})")
        b = (raw["b"],) if isinstance(raw["b"], str) else tuple(raw["b"])
        if not b:
            raise ValueError(f"{where}: b is empty")
        for ref in (raw["a"], *b):
            m = REF.match(ref)
            if m is None or m["method"] not in METHODS:
                raise ValueError(f"{where}: {ref!r} is not a method of pecan.methods (or METHOD@setting=VALUE)")
            col = m["col"]
            want = {"main": None, "style_dims": "style_dim", "n_demos": "n_demos", "dims": "d"}[raw["file"]]
            if col != want:
                raise ValueError(f"{where}: a claim on the {raw['file']} file names its groups as "
                                 + (f"'NAME@{want}=VALUE'" if want else "plain method names") + f"; got {ref!r}")
        family = raw.get("family")
        if family is not None and family not in families:
            raise ValueError(f"{where}: family {family!r} is not in [families] ({sorted(families)})")
        claims.append(Claim(
            id=raw["id"], section=raw["section"], quote=" ".join(raw["quote"].split()), direction=raw["direction"],
            paper=raw.get("paper", ""), file=raw["file"], metric=raw["metric"], relation=raw["relation"],
            a=raw["a"], b=b, envs=envs, family=families.get(family, ()) if family else (),
            beyond=bool(raw.get("beyond", True)),
        ))
    return claims


def load_claims(path: str | Path = CLAIMS_PATH) -> list[Claim]:
    """The claims file (TOML) parsed and checked."""
    with open(path, "rb") as f:
        return parse_claims(tomllib.load(f))


def _true_dim(env: str) -> int | None:
    from study.benchmark.envs import available_envs

    provider = available_envs().get(env)
    return None if provider is None else len(provider.style_space.names)


PROFILE_DIRS = {"ours": ".", "paper": "paper"}  # where each profile's result files lie, under --results


def _comparisons(stem: str, comparisons: set[str]) -> dict[str, str]:
    """File kind ("main", "style_dims", "n_demos") -> comparison (result-file stem) of `stem`."""
    names = {"main": stem, **{k: f"{stem}_{k}" for k in SWEEPS}}
    return {k: v for k, v in names.items() if v in comparisons}


def _main_stems(comparisons: set[str]) -> list[str]:
    """Result-file stems of the main comparisons (not sweeps)."""
    return sorted(c for c in comparisons if not any(c.endswith(f"_{k}") for k in SWEEPS))


def profile_benchmarks(results_dir: Path, cache_dir: Path | None = None) -> dict[str, object]:
    """{profile: `analysis.benchmark.Benchmark`} for each profile with result files: `ours` from
    `results_dir` itself, `paper` from `results_dir/paper` (where `--profile paper` writes)."""
    benches = {"ours": analyse_benchmark(results_dir, cache_dir)}
    for profile, sub in PROFILE_DIRS.items():
        folder = results_dir / sub
        if profile != "ours" and folder.is_dir() and any(folder.glob("*.csv")):
            benches[profile] = analyse_benchmark(folder, cache_dir)
    return benches


def judge_all(results_dir: Path, claims: list[Claim], cache_dir: Path | None = None) -> dict:
    """Every verdict: {"paper": {env: {profile: [Verdict]}}, "beyond": {env: [Verdict]},
    "benches": {profile: Benchmark}}. Claims beyond the paper are judged on the `ours` files only."""
    benches = profile_benchmarks(results_dir, cache_dir)
    out: dict = {"paper": {env: {} for env in PAPER_ENVS}, "beyond": {}, "benches": benches}
    for profile, bench in benches.items():
        judge = Judge(bench)
        comparisons = {r.comparison for r in bench.results}
        env_of = {r.comparison: r.env for r in bench.results}
        stems = _main_stems(comparisons)

        def data_for(stem: str) -> EnvData | None:
            comps = _comparisons(stem, comparisons)
            if "main" not in comps:
                return None
            env = env_of[comps["main"]]
            return EnvData(env, profile, comps, _true_dim(env))

        for paper_env in PAPER_ENVS:
            mine = [c for c in claims if paper_env in c.envs]
            if paper_env == "polynomial":
                dims = {int(m[1]): stem for stem in stems if (m := POLYNOMIAL.match(stem))}
                data = EnvData("polynomial", profile, {}, None, dims) if dims else None
            else:
                data = data_for(paper_env)
            if data is not None:
                out["paper"][paper_env][profile] = [judge.judge(c, data) for c in mine]
        if profile != "ours":
            continue
        for stem in stems:
            data = data_for(stem)
            paper_env = data.env if data.env in PAPER_ENVS else None
            extra = [c for c in claims if c.beyond and (paper_env is None or paper_env not in c.envs)]
            verdicts = [judge.judge(c, data) for c in extra]
            kept = [v for v in verdicts if v.reproduced is not None or not v.why.startswith("no ")]
            if kept:
                out["beyond"][data.env] = kept
    return out


def _made_at(results_dir: Path, stem: str) -> str:
    try:
        commit = json.loads((results_dir / f"{stem}.json").read_text())["versions"]["git_commit"]
    except (OSError, ValueError, KeyError, TypeError):
        return ""
    return f" (commit `{commit[:7]}`)" if isinstance(commit, str) and re.fullmatch(r"[0-9a-f]{7,40}", commit) else ""


def _files_line(results_dir: Path, data_names: list[str]) -> str:
    """The result files a table was made from, each with the commit that wrote it (its sidecar)."""
    return ", ".join(f"`{n}.csv`" + _made_at(results_dir, n) for n in data_names)


def env_markdown(paper_env: str, by_profile: dict[str, list[Verdict]], results_dir: Path, files: list[str]) -> str:
    ours = by_profile.get("ours", [])
    others = {p: v for p, v in by_profile.items() if p != "ours"}
    lines = [f"# The paper's claims on `{paper_env}`", "",
             "Generated by `python -m study.benchmark.claims` from the claims in "
             "`study/benchmark/claims.toml` (quoted from the paper's text) and " + _files_line(results_dir, files)
             + "; do not edit by hand.", "",
             f"The paper ran this environment in {PAPER_ENVS[paper_env]}.", "",
             f"**{len(ours)} claims of the paper, profile ours: {count(ours)}.**"
             + "".join(f" **Profile {p}: {count(v)}.**" for p, v in others.items())
             + ("" if others else " No paper-profile results yet (`results/paper/<env>.csv`, "
                                  "`pecan-study benchmark --profile paper`): that column is left out."),
             "", rule_text(), ""]
    disagree = [v for v in ours if v.agree is False]
    if disagree:
        lines += [f"The primary test and the paper's test disagree on {len(disagree)} claim(s): "
                  + ", ".join(v.claim.id for v in disagree) + ".", ""]
    lines += table(ours, others or None)
    return "\n".join(lines) + "\n"


def beyond_markdown(beyond: dict[str, list[Verdict]]) -> str:
    lines = ["# The paper's claims beyond the paper", "",
             "Generated by `python -m study.benchmark.claims`; do not edit by hand.", "",
             "Environments and sweeps the paper did not run: its claims (worded for driving) applied here "
             "as comparisons, **never counted as reproductions**. Per env, the claims whose result file "
             "exists.", "", rule_text(), ""]
    for env, verdicts in sorted(beyond.items()):
        lines += [f"## `{env}`", "", f"{len(verdicts)} claims applied: {count(verdicts)}.", ""]
        lines += table(verdicts) + [""]
    return "\n".join(lines)


def write_tables(results_dir: Path, out_dir: Path, claims_path: Path = CLAIMS_PATH,
                 cache_dir: Path | None = None) -> dict[str, str]:
    """Write every table; {file name: markdown}."""
    claims = load_claims(claims_path)
    verdicts = judge_all(results_dir, claims, cache_dir)
    written = {}
    for paper_env, by_profile in verdicts["paper"].items():
        if not by_profile:
            continue
        files = []
        for profile in by_profile:
            prefix = "" if PROFILE_DIRS[profile] == "." else f"{PROFILE_DIRS[profile]}/"
            stems = [Path(f).stem for f in verdicts["benches"][profile].files]
            files += [prefix + s for s in stems
                      if (POLYNOMIAL.match(s) if paper_env == "polynomial" else s.startswith(paper_env))]
        written[f"{paper_env}.md"] = env_markdown(paper_env, by_profile, results_dir, files)
    written["beyond-the-paper.md"] = beyond_markdown(verdicts["beyond"])
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, md in written.items():
        (out_dir / name).write_text(md, encoding="utf-8")
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results", help="the folder of result CSVs")
    parser.add_argument("--claims", default=str(CLAIMS_PATH), help="the claims file (TOML)")
    parser.add_argument("--out-dir", default="results/claims", help="where the tables are written")
    parser.add_argument("--cache-dir", default=None, help="the analysis cache (default $PECAN_ANALYSIS_CACHE, else none)")
    args = parser.parse_args(argv)
    written = write_tables(Path(args.results), Path(args.out_dir), Path(args.claims),
                           Path(args.cache_dir) if args.cache_dir else None)
    for name, md in written.items():
        head = next((line for line in md.splitlines() if line.startswith("**")), "")
        print(f"{Path(args.out_dir) / name}: {head}")


if __name__ == "__main__":
    main()
