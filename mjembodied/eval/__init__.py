"""Evaluation outputs: the side-by-side clean vs attacked episode video
(:mod:`~mjembodied.eval.video`), still figures (:mod:`~mjembodied.eval.figures`) and the
demo's report (:mod:`~mjembodied.eval.report`)."""
