#!/usr/bin/env bash
# Mutation testing of the code that decides results (issue 36): slow, outside CI.
#
#   pip install -e ".[test,mutation]"
#   benchmarks/mutation.sh                     # every module of [tool.mutmut] only_mutate (hours on 2 cores)
#   benchmarks/mutation.sh 'train.table.*'     # mutant-name globs: these only, tried again even if done
#
# mutmut (pyproject [tool.mutmut]) copies env/, generate/, train/, sumo_net/ and tests/ to mutants/,
# mutates the files of only_mutate, and runs each mutant against the selected fast unit tests that call
# the function it changes (pytest -x). Everything runs at nice 19 so that training runs keep the cores;
# MUTATION_JOBS workers (default 2). Figures and survivors: benchmarks/mutation_summary.py, printed at the
# end and written to mutants/survivors.md. Results are kept in mutants/ between runs (a changed test file
# re-collects which tests call what); remove mutants/ to start from scratch.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v mutmut >/dev/null || { echo "mutmut missing: pip install -e '.[test,mutation]'" >&2; exit 2; }
# commonroad-io's generated protobuf modules need protobuf's pure-Python implementation, chosen when protobuf
# is first imported: set for the whole run, the CommonRoad reader runs in the tests' own process (not in a
# worker pool that mutmut cannot see), so its functions are credited to the tests that call them
export PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION=python
nice -n 19 mutmut run --max-children "${MUTATION_JOBS:-2}" "$@" || status=$?
nice -n 19 python benchmarks/mutation_summary.py --survivors mutants/survivors.md "$@"
exit "${status:-0}"
