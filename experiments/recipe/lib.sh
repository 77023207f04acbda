# Shared by the recipe's scripts (sourced, not run).

# done_steps RUN: the iterations RUN's resumable checkpoint holds (0 for none). The checkpoint,
# not log.csv, because a process killed between writing `last/` and its logs leaves the logs
# behind (the next `--resume` rewrites them).
done_steps() {
  local n
  n=$(sed -n 's/^[{ ]*"iteration": *\([0-9][0-9]*\).*/\1/p' "$1/last/train_state.json" 2>/dev/null | head -n 1)
  echo "${n:-0}"
}
