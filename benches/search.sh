# Sourced by the bench scripts that compare builds on the default walk: `search` holds the
# --set arguments of the search they run. SEARCH=full (the default) runs every iteration and
# round, as builds before 2026-12-21 did, so that two builds do the same work; SEARCH=ended runs
# the planned rule's default, which ends a frame's search once it has stalled or settled.
case ${SEARCH:-full} in
  full) search=(--set swarm.stall_iterations=0 --set swarm.settle_deg=0) ;;
  ended) search=() ;;
  *) echo "SEARCH must be full or ended, not $SEARCH" >&2; exit 2 ;;
esac
