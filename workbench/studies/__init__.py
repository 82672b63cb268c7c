"""The study machinery: study files into runs, running them (process pool or Dask, resumable),
and what is made of their results: the report, Pareto fronts, the paper's trends, the
clairvoyant bound, the handling figures of a car."""
