"""The control-loop process: the loop glue, safety, timing, recorder, status and operator interface."""
