#!/usr/bin/env bash
# Regenerates docs/RESULTS.md and its figures in docs/figures/ from the built
# tools: the seven paper cases for all methods, and the gap protocol of
# ../shared/data/REFERENCE.md on the shared recordings (skipped when absent),
# followed by the hand-written reading of the numbers in docs/results_discussion.md.
#   scripts/make_results.sh            (after scripts/setup.sh)
# MOCAP_SHARED_DATA_DIR overrides the folder of the shared recordings;
# MOCAP_RESULTS_TRIALS (default 60) the gap windows per row, MOCAP_RESULTS_HISTORY_S
# (default 1) the seconds of capture before each gap that every method is given;
# MOCAP_RESULTS_JOBS (default: the number of cores) how many evaluations run at once;
# MOCAP_RESULTS_PAPER_SEEDS (default 20) the drives per paper case of the paper table and of
# the truth-unlike-the-model table,
# MOCAP_RESULTS_LAG_SEEDS (default 10) the drives per paper case of the lag study,
# MOCAP_RESULTS_LAG_TRIALS (default 10) its gap windows per row on the real captures;
# MOCAP_RESULTS_NEES_SEEDS (default 20) the drives per case of the NEES study;
# MOCAP_RESULTS_FAULT_SEEDS (default 3) and MOCAP_RESULTS_FAULT_TRIALS (default 6) the
# simulated drives and the faults of each kind per drive or capture of the fault study.
# The evaluations are independent and single-threaded; the accuracy columns do not depend
# on the load (offline ticks are bounded by iterations, not wall time), the p99 solve
# times of the paper table do: it runs first, alone.
set -euo pipefail
cd "$(dirname "$0")/.."
data_dir=${MOCAP_SHARED_DATA_DIR:-../shared/data}
trials=${MOCAP_RESULTS_TRIALS:-60}
history_s=${MOCAP_RESULTS_HISTORY_S:-1}
jobs=${MOCAP_RESULTS_JOBS:-$(nproc)}
build=${MOCAP_BUILD_DIR:-build}
out=docs/RESULTS.md
figures=docs/figures
mkdir -p "$figures"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

specs=("Vicon.c3d --body_prefix=boite"
       "Qualisys.c3d --markers=L_HDF,L_HDB,R_HDB,R_HDF"
       "kinematics_racing_propulsion.c3d --markers=Head1,Head2,Head3"
       "kinematics_racing_propulsion.c3d --markers=ForearmR1,ForearmR2,ForearmR3")

lags=0,1,2,5,10,20
lag_seeds=${MOCAP_RESULTS_LAG_SEEDS:-10}
lag_trials=${MOCAP_RESULTS_LAG_TRIALS:-10}
paper_seeds=${MOCAP_RESULTS_PAPER_SEEDS:-20}
echo "paper cases ($paper_seeds seeds)..." >&2
paper_load=$(cut -d' ' -f1-3 /proc/loadavg)
paper_start_s=$(date +%s)
"$build"/mocap_evaluate --cases=paper --seeds="$paper_seeds" --plots="$figures" --quiet >"$work/paper.txt"
paper_elapsed_s=$(( $(date +%s) - paper_start_s ))
echo "paper cases, truth unlike the model ($paper_seeds seeds)..." >&2
"$build"/mocap_evaluate --cases=paper --seeds="$paper_seeds" --truth=unlike --methods=ekf,window --quiet \
  >"$work/paper_unlike.txt"
echo "lag study, paper cases ($lag_seeds seeds)..." >&2
# Lags up to 20 need a window of at least 21 ticks (the default is 20).
"$build"/mocap_evaluate --cases=paper --lags=$lags --window=30 --seeds="$lag_seeds" --plots="$figures" --quiet \
  >"$work/lag_paper.txt"
# Every frame against the newest (the default window), and the window length.
for frames in newest all; do
  echo "frames study: --frames=$frames ($lag_seeds seeds)..." >&2
  "$build"/mocap_evaluate --cases=paper --lags=0,10 --seeds="$lag_seeds" --frames=$frames --quiet \
    >"$work/frames_$frames.txt"
done
window_cases=4,6,7
for window in 50 100; do
  echo "window length study: --window=$window ($lag_seeds seeds)..." >&2
  "$build"/mocap_evaluate --cases=$window_cases --lags=0,10 --seeds="$lag_seeds" --frames=newest --window=$window \
    --quiet >"$work/window_newest_$window.txt"
done
echo "window length study: --window=50 --frames=all ($lag_seeds seeds)..." >&2
"$build"/mocap_evaluate --cases=$window_cases --lags=0,10 --seeds="$lag_seeds" --frames=all --window=50 --quiet \
  >"$work/window_all_50.txt"
# The incremental window (the default) against the full one, at a long window
# (what the incremental solve is for) and on the lag study.
for window in 20 100; do
  echo "incremental window: --window=$window ($lag_seeds seeds)..." >&2
  "$build"/mocap_evaluate --cases=paper --seeds="$lag_seeds" --window=$window --methods=window,window_full \
    --quiet >"$work/incremental_$window.txt"
done
echo "incremental window: lag study ($lag_seeds seeds)..." >&2
"$build"/mocap_evaluate --cases=paper --lags=$lags --window=30 --seeds="$lag_seeds" --window_solve=full \
  --quiet >"$work/full_window_lags.txt"
nees_seeds=${MOCAP_RESULTS_NEES_SEEDS:-20}
for noise in model fitted adaptive; do
  echo "NEES study: --nees=$noise ($nees_seeds seeds)..." >&2
  "$build"/mocap_evaluate --nees=$noise --seeds="$nees_seeds" --quiet >"$work/nees_$noise.txt"
done
# The level fitted online, also on seeds 101.. (first run after its defaults were set).
"$build"/mocap_evaluate --nees=adaptive --seed=101 --seeds="$nees_seeds" --quiet \
  >"$work/nees_adaptive_101.txt"
if [ -d "$data_dir" ]; then
  for i in "${!specs[@]}"; do
    spec=${specs[$i]}
    file=${spec%% *}
    selection=${spec#* }
    while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do sleep 1; done
    echo "$file $selection ($trials trials per row)..." >&2
    # shellcheck disable=SC2086
    ( "$build"/mocap_evaluate --input="$data_dir/$file" $selection --max_trials="$trials" \
        --history_s="$history_s" --plots="$figures" --quiet >"$work/real$i.txt" 2>"$work/real$i.err" \
      || echo $? >"$work/real$i.failed" ) &
  done
  for i in "${!specs[@]}"; do
    spec=${specs[$i]}
    file=${spec%% *}
    selection=${spec#* }
    while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do sleep 1; done
    echo "lag study: $file $selection ($lag_trials trials per row)..." >&2
    # shellcheck disable=SC2086
    ( "$build"/mocap_evaluate --input="$data_dir/$file" $selection --lags=$lags --max_trials="$lag_trials" \
        --history_s="$history_s" --gaps_s=0.25,0.5,1 --quiet >"$work/lag_real$i.txt" 2>"$work/lag_real$i.err" \
      || echo $? >"$work/lag_real$i.failed" ) &
  done
  wait
  for i in "${!specs[@]}"; do
    for kind in real lag_real; do
      if [ -f "$work/$kind$i.failed" ]; then
        cat "$work/$kind$i.err" >&2
        exit 1
      fi
    done
  done
fi

# ---- Bad markers: the fault study (issue 13).
# MOCAP_RESULTS_FAULT_SEEDS (default 3) simulated drives, MOCAP_RESULTS_FAULT_TRIALS
# (default 6) faults of each kind per drive or capture. The captures must hold a
# 1 s swap with 1 s either side (Qualisys.c3d, 1.7 s, does not).
fault_seeds=${MOCAP_RESULTS_FAULT_SEEDS:-3}
fault_trials=${MOCAP_RESULTS_FAULT_TRIALS:-6}
faults=swap,ghost,jump,reacquire
fault_specs=("Vicon.c3d --body_prefix=boite"
             "kinematics_racing_propulsion.c3d --markers=Head1,Head2,Head3")
echo "fault study: simulated paper drive ($fault_seeds seeds, $fault_trials trials)..." >&2
"$build"/mocap_evaluate --faults=$faults --seeds="$fault_seeds" --fault_trials="$fault_trials" \
  --quiet >"$work/faults_sim.txt"
if [ -d "$data_dir" ]; then
  for i in "${!fault_specs[@]}"; do
    spec=${fault_specs[$i]}
    file=${spec%% *}
    selection=${spec#* }
    while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do sleep 1; done
    echo "fault study: $file $selection ($fault_trials trials)..." >&2
    # shellcheck disable=SC2086
    ( "$build"/mocap_evaluate --faults=$faults --input="$data_dir/$file" $selection \
        --fault_trials="$fault_trials" --quiet >"$work/faults_real$i.txt" 2>"$work/faults_real$i.err" \
      || echo $? >"$work/faults_real$i.failed" ) &
  done
  wait
  for i in "${!fault_specs[@]}"; do
    if [ -f "$work/faults_real$i.failed" ]; then
      cat "$work/faults_real$i.err" >&2
      exit 1
    fi
  done
fi
{
  echo "# Results"
  echo
  echo "Generated by \`scripts/make_results.sh\` on $(date -u +%Y-%m-%d) ($(nproc) cores,"
  echo "$(g++ --version | head -n1), Release build). Every number below comes from the commands"
  echo "shown; nothing is edited by hand."
  echo
  echo "## The paper's seven cases (simulated truck, Table IV)"
  echo
  echo "\`$build/mocap_evaluate --cases=paper --seeds=$paper_seeds --plots=$figures\` ($paper_seeds circle drives"
  echo "of 60 s per case, seeds 1..$paper_seeds, 10 Hz ticks, actuator models fitted once on a separate"
  echo "calibration drive; $paper_elapsed_s s to make). Each cell is the mean +- 95% interval over the drives."
  echo "ME = mean error, MAE = mean absolute error (estimate - truth), mm and mrad; hidden_RMSE over the"
  echo "hidden markers; p99_us = 99th percentile of the per-tick solve time (estimators only; the"
  echo "reference fills are not timed; load average when the table was made: $paper_load, the"
  echo "p99 means little above 1 on 2 cores). spline is offline (it uses frames after the gap). The"
  echo "lines after the table name, per case, the lowest RMSE_pos and hidden_RMSE and the methods"
  echo "whose intervals overlap it: a tie. ekf is the paper's filter (its actuator model fixed at"
  echo "the calibration), ekf_actuator the EKF with the actuator model in its state, as the window has it."
  echo
  echo '```'
  cat "$work/paper.txt"
  echo '```'
  echo
  echo "Figures per case N (the drive of seed 1): [trajectory]($(basename $figures)/case4_trajectory.svg),"
  echo "[x error]($(basename $figures)/case4_error_x.svg), [y error]($(basename $figures)/case4_error_y.svg),"
  echo "[yaw error]($(basename $figures)/case4_error_yaw.svg) (case 4 linked; \`caseN_*.svg\` for the others)."
  echo
  echo "### Truth unlike the model"
  echo
  echo "The same cases on a truck that differs from the estimators where they assume: transport delays"
  echo "of 0.37 s and 0.23 s (the models' are whole ticks, fitted as 4 and 2), marker noise 1.5 mm per axis"
  echo "(the estimators assume 1 mm), and the marker centroid, the estimators' body point P, 3 cm ahead of"
  echo "and 1 cm left of the rear axle, where the truck model's kinematics hold. Scored against the truth"
  echo "of P; the calibration drive is the same truck."
  echo
  echo "\`$build/mocap_evaluate --cases=paper --seeds=$paper_seeds --truth=unlike --methods=ekf,window\`"
  echo
  echo '```'
  cat "$work/paper_unlike.txt"
  echo '```'
  echo
  echo "## Real captures (gap protocol of REFERENCE.md)"
  echo
  if [ -d "$data_dir" ]; then
    echo "$trials gap windows per row, $history_s s of capture before each gap given to every"
    echo "method. Methods marked (offline) use the frames after the gap: \`spline\`, and the"
    echo "two-filter smoothers \`ekf_smoothed\` and \`window_smoothed\` (docs/smoothing.md), which see"
    echo "the same frames as the spline. \`window_converged\` is the window solved to Ceres' tolerances at"
    echo "every tick (up to 50 iterations, no early stop): beside \`window\`, it shows what the default's"
    echo "early stop changes where the pose is weakly determined."
    echo
    for i in "${!specs[@]}"; do
      spec=${specs[$i]}
      file=${spec%% *}
      selection=${spec#* }
      echo "\`$build/mocap_evaluate --input=$file $selection --max_trials=$trials --history_s=$history_s --plots=$figures\`"
      echo
      echo '```'
      cat "$work/real$i.txt"
      echo '```'
      echo
    done
  else
    echo "(skipped: $data_dir not found)"
  fi
  echo
  echo "## Accuracy against lag (\`--lag_ticks\`)"
  echo
  echo "Each estimator outputs the state L ticks back, smoothed with the L newer ticks (the window:"
  echo "its lagged state; the EKF: the fixed-lag Rauch-Tung-Striebel smoother; docs/formulation.md,"
  echo "\"Lagged estimates\"). The latency a user pays is L ticks (0.1 s each at 10 Hz)."
  echo
  echo "\`$build/mocap_evaluate --cases=paper --lags=$lags --window=30 --seeds=$lag_seeds --plots=$figures\`"
  echo "(as the paper table, over $lag_seeds drives per case, with a window of 30 ticks to hold the lag of 20;"
  echo "mean +- 95% interval over the drives; intervals that overlap are a tie)."
  echo
  echo '```'
  cat "$work/lag_paper.txt"
  echo '```'
  echo
  echo "![hidden-marker RMSE against lag]($(basename $figures)/lag_hidden_rmse.svg)"
  echo "![position RMSE against lag]($(basename $figures)/lag_position_rmse.svg)"
  echo
  if [ -d "$data_dir" ]; then
    echo "Real captures, the gap protocol at every frame (a tick is a frame: 0.01 s at 100 Hz), gaps"
    echo "of 0.25-1 s, $lag_trials windows per row; each trial gets the longest lag's frames after its window;"
    echo "a window shorter than lag + 1 ticks is lengthened to lag + 1 (the spatial default is 20)."
    echo
    for i in "${!specs[@]}"; do
      spec=${specs[$i]}
      file=${spec%% *}
      selection=${spec#* }
      echo "\`$build/mocap_evaluate --input=$file $selection --lags=$lags --max_trials=$lag_trials --history_s=$history_s --gaps_s=0.25,0.5,1\`"
      echo
      echo '```'
      cat "$work/lag_real$i.txt"
      echo '```'
      echo
    done
  fi
  echo "## Every frame (\`--frames\`)"
  echo
  echo "The capture runs at 100 Hz, the estimators at 10 Hz ticks. \`--frames=newest\` (the paper's"
  echo "decimation, the default) uses the newest frame of each tick; \`--frames=all\` uses all ten: the"
  echo "window keeps a state per frame and solves once per tick, the EKF fuses every frame"
  echo "(docs/formulation.md, \"Every frame\"). seen_RMSE_pos: the position error over the ticks where"
  echo "every marker is seen; hidden_RMSE: the hidden markers' error. Default window (20 ticks)."
  echo
  for frames in newest all; do
    echo "\`$build/mocap_evaluate --cases=paper --lags=0,10 --seeds=$lag_seeds --frames=$frames\`"
    echo
    echo '```'
    cat "$work/frames_$frames.txt"
    echo '```'
    echo
  done
  echo "What every frame costs per tick is measured by \`BM_WindowTickFramesLag\` (bench/README.md): a"
  echo "benchmark, not this script, since it depends on the machine."
  echo
  echo "## Window length"
  echo
  echo "The cases where the window's length could matter (hidden markers: $window_cases), at lags 0 and"
  echo "10; the default window of 20 ticks is the first table of the section above (\`--frames=newest\`)"
  echo "and the second (\`--frames=all\`)."
  echo
  for window in 50 100; do
    echo "\`$build/mocap_evaluate --cases=$window_cases --lags=0,10 --seeds=$lag_seeds --frames=newest --window=$window\`"
    echo
    echo '```'
    cat "$work/window_newest_$window.txt"
    echo '```'
    echo
  done
  echo "\`$build/mocap_evaluate --cases=$window_cases --lags=0,10 --seeds=$lag_seeds --frames=all --window=50\`"
  echo
  echo '```'
  cat "$work/window_all_50.txt"
  echo '```'
  echo
  echo "## Incremental window (\`--window_solve=incremental\`, the default)"
  echo
  echo "The default window: the newest 10 ticks in the Ceres problem, the window's older ticks summarized by the"
  echo "marginalization prior and solved with the rest only while the newest pose is uncertain (markers"
  echo "hidden), when markers reappear after an occlusion longer than the active part, a fault is found late"
  echo "or the summary's linearization is off (docs/formulation.md, \"Incremental window\"). Against the full"
  echo "window of the same length, $lag_seeds drives per case; resolves: ticks solved over the whole window,"
  echo "per drive; p99_us: the tick's 99th percentile, measured here under the"
  echo "load of this script (the benchmark BM_WindowTickSolve measures the cost: bench/README.md)."
  echo
  for window in 20 100; do
    echo "\`$build/mocap_evaluate --cases=paper --seeds=$lag_seeds --window=$window --methods=window,window_full\`"
    echo
    echo '```'
    cat "$work/incremental_$window.txt"
    echo '```'
    echo
  done
  echo "The lag study of \"Accuracy against lag\" (the incremental window, its active part"
  echo "lengthened to lag + 1 ticks where the lag needs it) with the full window instead:"
  echo
  echo "\`$build/mocap_evaluate --cases=paper --lags=$lags --window=30 --seeds=$lag_seeds --window_solve=full\`"
  echo
  echo '```'
  cat "$work/full_window_lags.txt"
  echo '```'
  echo
  echo "The real-capture tables above hold \`window_full\` beside \`window\` (both at the"
  echo "spatial default window of 20 ticks, frames as ticks)."
  echo
  echo "## Pose NEES (consistency of the reported covariance)"
  echo
  echo "Per tick the pose NEES (x, y, yaw; wrapped yaw; the estimate's pose_covariance) against the"
  echo "simulator's truth, averaged over $nees_seeds seeds (ANEES), on paper cases 1, 4 (all markers"
  echo "hidden 15 s) and 6 (two hidden, 2 s x 3); seen: ticks with every marker seen, hidden: at"
  echo "least one hidden. A consistent estimator reads 3 with 95% of the ticks inside the band."
  echo "ekf_actuator: the EKF with the truck's actuator model in its state, as the window has it"
  echo "(\`--ekf_estimate_actuator\`; docs/formulation.md, \"The actuator model in the EKF's state\")."
  echo "\`--nees=fitted\`: the same with the process noise fitted on the calibration drive"
  echo "(mocap/model/process_noise_fit.h); the last lines give the dead-reckoning NEES per horizon"
  echo "on that drive for the estimators' noise and for the fitted one. \`--nees=adaptive\`: both"
  echo "modes fit their process noise's level online on their own dead reckoning while markers are"
  echo "seen (\`--adapt_process_noise\`, mocap/estimation/dead_reckoning_level.h; docs/formulation.md),"
  echo "on seeds 1.. and on seeds 101.. (first run only after the defaults were set)."
  echo
  for noise in model fitted adaptive adaptive_101; do
    if [ "$noise" = adaptive_101 ]; then
      echo "\`$build/mocap_evaluate --nees=adaptive --seed=101 --seeds=$nees_seeds\`"
    else
      echo "\`$build/mocap_evaluate --nees=$noise --seeds=$nees_seeds\`"
    fi
    echo
    echo '```'
    cat "$work/nees_$noise.txt"
    echo '```'
    echo
  done
  echo
  echo "## Bad markers: the fault study"
  echo
  echo "Faults injected at seeded random times (src/eval/fault_study.h): two markers swapped for"
  echo "1 s, a ghost 2 cm from a marker for 0.5 s, a marker jumping 5 cm for 3 frames, a marker"
  echo "hidden 0.5 s and re-acquired 1 cm off for 1 s. Every error is against the same method's"
  echo "run on the unfaulted recording (RMSE of all marker outputs; position of the body point)."
  echo "Both modes gate each marker by chi-square (docs/formulation.md, \"Gate\")."
  echo
  echo "\`$build/mocap_evaluate --faults=$faults --seeds=$fault_seeds --fault_trials=$fault_trials\`"
  echo
  cat "$work/faults_sim.txt"
  echo
  if [ -d "$data_dir" ]; then
    for i in "${!fault_specs[@]}"; do
      spec=${fault_specs[$i]}
      file=${spec%% *}
      selection=${spec#* }
      echo "\`$build/mocap_evaluate --faults=$faults --input=$file $selection --fault_trials=$fault_trials\`"
      echo
      cat "$work/faults_real$i.txt"
      echo
    done
  fi
  if [ -f docs/results_discussion.md ]; then
    echo
    cat docs/results_discussion.md
  fi
} > "$out.tmp"
mv "$out.tmp" "$out"

echo "wrote $out and $figures/"
