"""Clock synchronisation: QR lead-in scan, camera and pad clock fits, pairing on the host clock.

Library code only (no stage orchestration); the stages in `pipeline/stages/` call it.
"""
