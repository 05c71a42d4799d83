# A toy pipeline of four tasks used by the engine tests (also the engine tests: tests/test_engine_*.py).
paths: {tasks: tasks, datasets: datasets, cache: cache, results: results}
datasets:
  toy:
    adapter: toy
    root: data
params:
  load: {repeat: 4}
  combine: {offset: 1.0, label: "a"}
  summary: {precision: 3}
variants:
  shifted: {combine.offset: 5.0}
tasks:
  load:
    fn: tasks/toy.py:load
    inputs: [source]
    params: [load.repeat]
  transform:
    fn: tasks/toy.py:transform
    inputs: [load]
  combine:
    fn: tasks/toy.py:combine
    inputs: [transform]
    params: [combine]
  summary:
    fn: tasks/toy.py:summary
    scope: aggregate
    inputs: [combine]
    params: [summary.precision]
    export: {summary.csv: "results/{dataset}/{variant}/summary.csv"}
  compare:
    fn: tasks/toy.py:compare
    scope: report
    inputs: [summary]
    export: {compare.csv: "results/{dataset}/compare.csv"}
defaults: {targets: [all]}
targets:
  all: [summary]
  report: [compare]
