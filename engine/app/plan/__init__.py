"""`tiltlab plan`: a resolution procedure written from the question, with its operating characteristic
(docs/planning.md). The maths is in engine/model (plan_ladder.py, plan_dwell.py, plan_oc.py); here the
checker times the moves, the file is written, and `--verify` runs it on the station's simulation."""
