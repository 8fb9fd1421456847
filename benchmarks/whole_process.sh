#!/bin/sh
# The whole process, A/B: two builds of the tool calibrate the same simulated
# recordings in one run, alternating, and the medians are compared.
#
#   benchmarks/whole_process.sh OLD_FIELDCAL NEW_FIELDCAL [SAMPLES [RUNS [THREADS [OUT_DIR]]]]
#
# SAMPLES: comma-separated sample counts (default 500,5000,10000,50000,1000000);
# RUNS: runs of each build per count (default 7); THREADS: --num_threads
# (default 1). Each run is `fieldcal calibrate --input sim_N.csv
# --select_static=false --num_threads THREADS --timings --output FILE`, the
# recording written once by NEW's `simulate --samples N` (seed 1). Prints,
# per count, each build's median wall and CPU seconds of the whole process
# (CPU: user + system of the child), the ratios old / new, and the loading
# rate (the file's bytes over the `load` stage's CPU time, so one core's
# rate on a shared machine), and whether the two builds' last calibration
# files are the same once their timings are left aside. Needs python3.
# Run from the top of the repository.
set -eu
old=$1
new=$2
samples=${3:-500,5000,10000,50000,1000000}
runs=${4:-7}
threads=${5:-1}
out=${6:-/tmp/fieldcal_whole_process}
mkdir -p "$out"
python3 - "$old" "$new" "$samples" "$runs" "$threads" "$out" <<'PY'
import json, os, resource, statistics, subprocess, sys, time
old, new, samples, runs, threads, out = sys.argv[1:]
runs, builds = int(runs), {"old": old, "new": new}

def child_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime

def run(binary, csv, output):
    cpu, wall = child_cpu(), time.perf_counter()
    done = subprocess.run(
        [binary, "calibrate", "--input", csv, "--select_static=false",
         "--num_threads", threads, "--timings", "--output", output],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall, cpu = time.perf_counter() - wall, child_cpu() - cpu
    if done.returncode != 0:
        sys.exit("%s failed on %s: %s" % (binary, csv, done.stderr.strip()))
    load = [float(line.split()[2]) / 1e3 for line in done.stderr.splitlines()
            if line.startswith("load ")]
    return wall, cpu, load[0]

print("threads %s, %d runs each, medians; ratio = old / new" % (threads, runs))
print("| samples | MB | old wall s | new wall s | wall ratio | old CPU s "
      "| new CPU s | CPU ratio | old load MB/s | new load MB/s | same file |")
print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")

def without_timings(path):
    with open(path) as f:
        cal = json.load(f)
    cal.pop("timings", None)
    return cal
for n in samples.split(","):
    csv = os.path.join(out, "sim_%s.csv" % n)
    if not os.path.exists(csv):
        subprocess.run([new, "simulate", "--samples", n, "--output", csv],
                       check=True, stdout=subprocess.DEVNULL)
    mb = os.path.getsize(csv) / 1e6
    times = {name: [] for name in builds}
    for r in range(runs):
        order = ["old", "new"] if r % 2 == 0 else ["new", "old"]
        for name in order:
            times[name].append(run(builds[name], csv,
                                   os.path.join(out, "cal_%s.json" % name)))
    med = {name: [statistics.median(t[k] for t in times[name])
                  for k in range(3)] for name in builds}
    (ow, oc, ol), (nw, nc, nl) = med["old"], med["new"]
    same = (without_timings(os.path.join(out, "cal_old.json")) ==
            without_timings(os.path.join(out, "cal_new.json")))
    print("| %s | %.1f | %.4f | %.4f | %.2f | %.4f | %.4f | %.2f | %.0f | %.0f | %s |"
          % (n, mb, ow, nw, ow / nw, oc, nc, oc / nc, mb / ol, mb / nl,
             "yes" if same else "no"))
    sys.stdout.flush()
PY
