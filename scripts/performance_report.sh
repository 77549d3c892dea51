#!/usr/bin/env bash
# Measures what docs/performance.md reports and writes it to OUT.md: loflat_bench's per-stage and
# per-pair times of both presets at 640x480 (bf16, 2 threads), the shipped weights' bf16-vs-fp32
# agreement, the 1600x1200 `loflat` pair with its peak resident memory, the dev benchmarks
# against SIFT and the dev reconstructions against COLMAP's SIFT, each figure with the command
# that measured it.
#   scripts/performance_report.sh [--quick] [--dev DIR] [--recon DIR] OUT.md
# --dev DIR reuses the results of an earlier `scripts/dev_benchmarks.sh DIR` run instead of
# running it; --recon DIR those of `scripts/dev_reconstructions.sh DIR` (the longest steps;
# --quick runs no reconstructions). --quick tests this script: one repeat at 320x240, no 1600x1200
# run, one RANSAC run per pair; its figures are not for comparison. Raw outputs stay in
# ${LOFLAT_BUILD_DIR:-build}/performance/. Run alone: other processes on the cores change every
# figure.
set -euo pipefail

usage() {
  echo "usage: scripts/performance_report.sh [--quick] [--dev DIR] [--recon DIR] OUT.md" >&2
  exit 2
}

fail() {
  echo "performance_report: $*" >&2
  exit 1
}

quick=0
dev=""
recon=""
out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1 ;;
    --dev)
      [ $# -ge 2 ] || usage
      dev=$(realpath -m "$2")
      shift
      ;;
    --recon)
      [ $# -ge 2 ] || usage
      recon=$(realpath -m "$2")
      shift
      ;;
    --help | -h) usage ;;
    -*) echo "performance_report: unknown option $1" >&2 && usage ;;
    *)
      [ -z "$out" ] || usage
      out=$(realpath -m "$1")
      ;;
  esac
  shift
done
[ -n "$out" ] || usage
cd "$(dirname "$0")/.."

build=${LOFLAT_BUILD_DIR:-build}
bench=$build/bin/loflat_bench
[ -x "$bench" ] || fail "$bench is not built (build it first: scripts/build.sh)"
[ -f models/DEFAULT ] || fail "models/DEFAULT is missing: no shipped weights to check bf16 with"
weights=models/$(cat models/DEFAULT)
[ -f "$weights" ] || fail "$weights (named by models/DEFAULT) is missing"
[ "$quick" = 1 ] || [ -x /usr/bin/time ] || fail "/usr/bin/time is missing (Debian: apt-get install time)"
if [ -n "$dev" ]; then
  [ -f "$dev/summary.md" ] || fail "$dev/summary.md is missing: not a scripts/dev_benchmarks.sh result"
else
  [ -x "$build/bin/loflat_eval_pairs" ] || fail "$build/bin/loflat_eval_pairs is not built"
fi
if [ -n "$recon" ]; then
  [ -f "$recon/summary.md" ] || fail "$recon/summary.md is missing: not a scripts/dev_reconstructions.sh result"
elif [ "$quick" = 0 ]; then
  [ -x "$build/bin/loflat_reconstruct" ] || fail "$build/bin/loflat_reconstruct is not built"
fi
command -v python3 > /dev/null || fail "python3 is missing"
mkdir -p "$(dirname "$out")"

# The fast path runs bf16 only on CPUs with AVX512-BF16; elsewhere the tools run float32.
path=fp32
grep -qw avx512_bf16 /proc/cpuinfo && path=bf16

raw=$build/performance
mkdir -p "$raw"
rm -f "$raw"/*.txt "$raw"/*.cmd

if [ "$quick" = 1 ]; then
  size=320x240 repeats_loflat=1 repeats_small=1 repeats_agreement=1 ransac_runs=1
else
  size=640x480 repeats_loflat=5 repeats_small=9 repeats_agreement=2 ransac_runs=5
fi
steps=4  # two presets, the dev benchmarks, writing
[ "$path" = bf16 ] && steps=$((steps + 1))
[ "$quick" = 1 ] || steps=$((steps + 1))
[ -n "$dev" ] && steps=$((steps - 1))
[ "$quick" = 0 ] && [ -z "$recon" ] && steps=$((steps + 1))

start=$(date +%s)
load_at_start=$(cut -d' ' -f1-3 /proc/loadavg)
step=0
progress() {
  step=$((step + 1))
  echo "performance_report: [$step/$steps] $* ($(($(date +%s) - start)) s so far)" >&2
}

# run NAME COMMAND...: runs COMMAND with its output in $raw/NAME.txt and the command line in
# $raw/NAME.cmd, for the report to quote.
run() {
  local name=$1
  shift
  echo "$*" > "$raw/$name.cmd"
  if ! "$@" > "$raw/$name.txt" 2>&1; then
    tail -n 5 "$raw/$name.txt" >&2
    fail "'$*' failed; its output: $raw/$name.txt"
  fi
}

for config in loflat loflat-s; do
  repeats=$repeats_loflat
  [ "$config" = loflat-s ] && repeats=$repeats_small
  progress "loflat_bench $config $size, --repeats $repeats"
  run "speed_$config" "$bench" --config "$config" --size "$size" --threads 2 \
    --repeats "$repeats" --paths "$path" --no_accuracy
done
if [ "$path" = bf16 ]; then
  progress "loflat_bench bf16 against fp32 with $weights"
  run agreement "$bench" --weights "$weights" --size "$size" --threads 2 \
    --repeats "$repeats_agreement" --paths fp32,bf16,bf16all
fi
if [ "$quick" = 0 ]; then
  progress "loflat_bench loflat 1600x1200 under /usr/bin/time -v"
  run large_loflat /usr/bin/time -v "$bench" --config loflat --size 1600x1200 --threads 2 \
    --repeats 1 --paths "$path" --no_accuracy
fi
if [ -z "$dev" ]; then
  dev=$(realpath -m "$raw/dev")
  rm -rf "$dev"
  progress "scripts/dev_benchmarks.sh (LoFLAT and SIFT on seven benchmarks; the longest step)"
  echo "scripts/dev_benchmarks.sh $raw/dev --ransac_runs $ransac_runs" > "$raw/dev.cmd"
  scripts/dev_benchmarks.sh "$raw/dev" --ransac_runs "$ransac_runs" > "$raw/dev.txt" ||
    fail "scripts/dev_benchmarks.sh failed; its log: $raw/dev.txt"
fi
recon_measured=0
if [ "$quick" = 0 ] && [ -z "$recon" ]; then
  recon=$(realpath -m "$raw/recon")
  rm -rf "$recon"
  progress "scripts/dev_reconstructions.sh (LoFLAT and COLMAP SIFT on four scenes)"
  scripts/dev_reconstructions.sh "$recon" > "$raw/recon.txt" 2>&1 ||
    fail "scripts/dev_reconstructions.sh failed; its log: $raw/recon.txt"
  recon_measured=1
fi

progress "writing $out"
cpu=$(grep -m1 '^model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')
cores=$(grep -c '^processor' /proc/cpuinfo)
commit=$(git rev-parse --short HEAD 2> /dev/null || echo unknown)
changes=$(GIT_OPTIONAL_LOCKS=0 git status --porcelain --untracked-files=no 2> /dev/null || true)
dirty=0
[ -n "$changes" ] && dirty=1
python3 - "$out" "$raw" "$dev" "$quick" "$path" "$cpu" "$cores" "$commit" "$dirty" \
  "$(date '+%Y-%m-%d %H:%M %Z')" "$load_at_start" "$weights" "$recon" "$recon_measured" << 'PY'
import json, os, re, sys, time

(out, raw, dev, quick, path, cpu, cores, commit, dirty, date, load, weights, recon,
 recon_measured) = sys.argv[1:]
quick = quick == "1"


def fail(message):
    sys.exit(f"performance_report: {message}")


def read(name):
    with open(os.path.join(raw, name)) as f:
        return f.read()


def command(name):
    return read(name + ".cmd").strip()


STAGES = ("backbone (2 images)", "coarse transformer", "coarse matching", "fine (")
PEAKS = re.compile(r"^(measured peaks|peaks again after the stages), (\d+) threads \(GFLOP/s\): (.*)$")
CONFIG = re.compile(r"^config (\S+)\s+\|\s+(\d+x\d+) pair\s+\|\s+(\d+) threads\s+\|\s+([\d.]+) M "
                    r"parameters\s+\|\s+median of (\d+)$")
PER_PAIR = re.compile(r"^(\S+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)(.*)$")


def parse_bench(name):
    """loflat_bench's output (inference/tools/loflat_bench.cc) as one dict per config block."""
    text = read(name + ".txt")
    result = {"configs": [], "peaks": {}, "agreement": [], "cpu": "", "blas": ""}
    block = None
    in_per_pair = False
    for line in text.splitlines():
        if line.startswith("CPU: "):
            result["cpu"] = line[5:]
        elif line.startswith("BLAS: sgemm_ from "):
            result["blas"] = os.path.basename(line.split(" from ", 1)[1])
        elif m := PEAKS.match(line):
            result["peaks"][m.group(1)] = m.group(3)
        elif line.startswith("the peaks moved by"):
            result["drift"] = line
        elif m := CONFIG.match(line):
            block = {"config": m.group(1), "size": m.group(2), "threads": m.group(3),
                     "parameters": m.group(4), "repeats": m.group(5), "stages": [], "pairs": {}}
            result["configs"].append(block)
            in_per_pair = False
        elif block is not None and line.startswith(STAGES):
            # "%-26s %-10s %10.1f %9.2f %9.1f %6.0f%% of ...", or "-" and a reason if skipped.
            stage, rest = line[:26].strip(), line[27:].split(None, 4)
            skipped = len(rest) >= 4 and rest[1] == "-"
            if len(rest) < 5 and not skipped:
                fail(f"cannot read the stage row '{line}' of {raw}/{name}.txt")
            block["stages"].append({"stage": stage, "path": rest[0], "ms": rest[1],
                                    "gmac": rest[2], "gflops": "-" if skipped else rest[3],
                                    "share": " ".join(rest[3:]) if skipped else rest[4]})
        elif line.startswith("path ") and "per pair, cached feats ms" in line:
            in_per_pair = True
        elif in_per_pair and (m := PER_PAIR.match(line)):
            block["pairs"][m.group(1)] = {"backbone": float(m.group(2)), "image": float(m.group(3)),
                                          "pair": float(m.group(4)), "full": float(m.group(5)),
                                          "note": m.group(6).strip()}
        elif line.startswith("peak resident memory so far: "):
            in_per_pair = False
            if block is not None:
                block["rss"] = line[len("peak resident memory so far: "):]
        elif " vs fp32 (" in line:
            result["agreement"].append(line)
        elif m := re.match(r"^\s*Maximum resident set size \(kbytes\): (\d+)$", line):
            result["max_rss_kb"] = int(m.group(1))
        elif m := re.match(r"^\s*Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)$", line):
            result["wall"] = m.group(1)
    if not result["configs"] or not all(b["stages"] and b["pairs"] for b in result["configs"]):
        fail(f"no stage or per-pair rows in {raw}/{name}.txt (its format changed?)")
    return result


def ms(value):
    return f"{value:,.0f}" if value >= 1000 else f"{value:.1f}"


lines = []
emit = lines.append


def code(*commands):
    emit("```bash")
    for c in commands:
        emit(c)
    emit("```")
    emit("")


state = ("with uncommitted changes to tracked files" if dirty == "1" else "clean tree")
emit("# Performance")
emit("")
emit(f"Generated by `scripts/performance_report.sh{' --quick' if quick else ''}` on {date} from "
     f"commit `{commit}` ({state}), on {cpu}, {cores} cores (load average at the start: {load}).")
emit("")
if quick:
    emit("**A `--quick` test run of the script**: one repeat at 320x240, no 1600x1200 run; its "
         "figures are not for comparison.")
    emit("")
emit("Every figure below is from this one run, each under the command that measured it; rerun "
     "the script to replace them all. The speed of a shared machine moves over hours, and not "
     "alike for all kinds of work: compare figures of one document only, and builds before and "
     "after a change with `scripts/bench_ab.sh`, which alternates them.")
emit("")

# ---- Speed
speed = {c: parse_bench(f"speed_{c}") for c in ("loflat", "loflat-s")}
first = speed["loflat"]
size = first["configs"][0]["size"]
emit("## Speed")
emit("")
emit(f"`loflat_bench` with random weights (the time does not depend on them); CPU: "
     f"{first['cpu']}; float32 BLAS: `{first['blas']}`. What the stages, the per-image and "
     f"per-pair split and the shares of the measured peaks mean: the README's \"Benchmarks\".")
emit("")
emit(f"### {size} pair, {path}, {first['configs'][0]['threads']} threads")
emit("")
code(*(command(f"speed_{c}") for c in speed))
emit("| preset (parameters, median of) | per image: backbone | per image: all | "
     "per pair, cached features | full pair |")
emit("|---|---|---|---|---|")
for c, r in speed.items():
    b = r["configs"][0]
    p = b["pairs"][path]
    note = f" {p['note']}" if p["note"] else ""
    emit(f"| `{c}` ({b['parameters']} M, {b['repeats']}) | {ms(p['backbone'])} ms | "
         f"{ms(p['image'])} ms | {ms(p['pair'])} ms | {ms(p['full'])} ms{note} |")
emit("")
emit("| preset | stage | ms | GMAC | GFLOP/s | share of the measured peaks of its kinds of work |")
emit("|---|---|---|---|---|---|")
for c, r in speed.items():
    for s in r["configs"][0]["stages"]:
        emit(f"| `{c}` | {s['stage']} | {s['ms']} | {s['gmac']} | {s['gflops']} | {s['share']} |")
emit("")


def peaks_table(runs):
    emit("| run | peaks at start-up, GFLOP/s | after the stages | drift |")
    emit("|---|---|---|---|")
    for name, r in runs.items():
        emit(f"| {name} | {r['peaks'].get('measured peaks', '-')} | "
             f"{r['peaks'].get('peaks again after the stages', '-')} | {r.get('drift', '-')} |")
    emit("")


peaks_table({f"`{c}`": r for c, r in speed.items()})

if os.path.exists(os.path.join(raw, "agreement.txt")):
    a = parse_bench("agreement")
    b = a["configs"][0]
    emit(f"### bf16 against fp32, shipped weights (`{weights}`)")
    emit("")
    code(command("agreement"))
    emit(f"| path (`{b['config']}`, {b['size']}, median of {b['repeats']}) | per pair, cached "
         f"features | full pair |")
    emit("|---|---|---|")
    for p, t in b["pairs"].items():
        emit(f"| {p} | {ms(t['pair'])} ms | {ms(t['full'])} ms |")
    emit("")
    for line in a["agreement"]:
        emit(f"- {line}")
    emit("")
    peaks_table({f"`{b['config']}`, shipped weights": a})

if os.path.exists(os.path.join(raw, "large_loflat.txt")):
    g = parse_bench("large_loflat")
    b = g["configs"][0]
    p = b["pairs"][path]
    if "max_rss_kb" not in g:
        fail(f"no 'Maximum resident set size' in {raw}/large_loflat.txt")
    kb = g["max_rss_kb"]
    emit(f"### {b['size']} `loflat` pair, {path}, {b['threads']} threads, peak memory")
    emit("")
    code(command("large_loflat"))
    stages = ", ".join(f"{s['stage']} {s['ms']} ms" for s in b["stages"])
    emit(f"- full pair {p['full'] / 1000:.1f} s, per pair with cached features "
         f"{p['pair'] / 1000:.1f} s, per image {p['image'] / 1000:.1f} s; stages: {stages}")
    emit(f"- peak resident memory {kb / 1048576:.1f} GiB ({kb:,} KB, `/usr/bin/time -v`); "
         f"loflat_bench's own count: {b.get('rss', '-')}; wall clock of the whole run "
         f"{g.get('wall', '-')}")
    emit(f"- {g.get('drift', 'no peak drift line')}")
    emit("")

# ---- Accuracy
names = []
with open(os.path.join(dev, "summary.md")) as f:
    summary = [l.rstrip("\n") for l in f if l.strip()]
if len(summary) < 3 or not summary[0].startswith("| benchmark"):
    fail(f"{dev}/summary.md is not scripts/dev_benchmarks.sh's table")
for row in summary[2:]:
    names.append(row.split("|")[1].strip().rsplit(" (", 1)[0])
heads, runs, description = [], set(), ""
for n in names:
    try:
        with open(os.path.join(dev, f"{n}.txt")) as f:
            head = f.readline().strip()
        with open(os.path.join(dev, f"{n}.json")) as f:
            matchers = json.load(f)["matchers"]
    except (OSError, ValueError) as e:
        fail(f"cannot read the {n} results in {dev}: {e}")
    m = re.search(r", mean of (\d+) RANSAC runs$", head)
    runs.add(int(m.group(1)) if m else 1)
    head = re.sub(r", mean of \d+ RANSAC runs$", "", head)
    heads.append(head)
    description = description or next(x["description"] for x in matchers if x["name"] == "loflat")
if len(runs) != 1:
    fail(f"the benchmarks in {dev} were run with different --ransac_runs ({sorted(runs)})")
ransac_runs = runs.pop()
reused = not os.path.exists(os.path.join(raw, "dev.cmd"))
emit("## Accuracy")
emit("")
loflat = re.match(r"^LoFLAT '([^']+)', (.+), (NCC-refined|fine-stage) ends$", description)
if loflat:
    description = f"`{loflat.group(1)}`, `{loflat.group(2)}`, {loflat.group(3)} ends"
emit(f"The dev benchmarks of `../shared/data` for LoFLAT ({description}) and OpenCV SIFT, "
     f"{'mean of ' + str(ransac_runs) + ' RANSAC runs' if ransac_runs > 1 else 'one RANSAC run'} "
     "per pair (the protocol: the README's \"Two-view benchmark\"; training and the figures of "
     "each weights file: `models/README.md`).")
emit("")
if reused:
    stamp = time.strftime("%Y-%m-%d %H:%M %Z", time.localtime(
        os.path.getmtime(os.path.join(dev, "summary.md"))))
    options = ""
    if loflat and loflat.group(2) not in (weights, "random weights"):
        options += f" --weights {loflat.group(2)}"
    if ransac_runs > 1:
        options += f" --ransac_runs {ransac_runs}"
    if loflat and loflat.group(3) == "fine-stage":
        options += " --no_refine"
    code(f"scripts/dev_benchmarks.sh OUT_DIR{options}")
    emit(f"(reused: the results in `{dev}`, written {stamp}, not measured by this run.)")
    emit("")
else:
    code(command("dev"))
emit("\n".join(summary))
emit("")
emit("LoFLAT within 3 px: on scenes with depth maps, the share of depth-checked matches whose "
     "image-1 end lies within 3 px of the depth-projected truth.")
emit("")
for head in heads:
    emit(f"- {head}")
emit("")

# ---- Reconstructions
emit("## Reconstructions")
emit("")
if not recon:
    emit("Not run by `--quick`.")
else:
    with open(os.path.join(recon, "summary.md")) as f:
        table = f.read().strip()
    emit("`loflat_reconstruct --matcher both` on the dev scenes with ground truth: LoFLAT's "
         "default pipeline and COLMAP's own SIFT pipeline in the same run (the README's "
         "\"From photos to a scored model\"). AUC of the all-pairs relative pose error in "
         "degrees; the worst rotation error is that of the worst registered camera after the "
         "Sim3 alignment; times in seconds.")
    emit("")
    code("scripts/dev_reconstructions.sh OUT_DIR")
    if recon_measured != "1":
        stamp = time.strftime("%Y-%m-%d %H:%M %Z", time.localtime(
            os.path.getmtime(os.path.join(recon, "summary.md"))))
        emit(f"(reused: the results in `{recon}`, written {stamp}, not measured by this run.)")
        emit("")
    emit(table)

# What follows the marker in the existing document (measurements behind design choices, each
# with how it was measured) is kept as it is: those are not rerun by this script.
MARKER = "<!-- kept by performance_report.sh: not regenerated -->"
kept = ""
if os.path.exists(out):
    with open(out) as f:
        previous = f.read()
    if MARKER in previous:
        kept = previous[previous.index(MARKER):]
with open(out, "w") as f:
    f.write("\n".join(lines) + "\n" + ("\n" + kept if kept else ""))
PY
echo "performance_report: wrote $out in $(($(date +%s) - start)) s; raw outputs in $raw" >&2
