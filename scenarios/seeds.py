"""The seed split (docs/design.md §3): detector and policy training render seeds >= 10000; every evaluation,
test and benchmark uses seeds < 10000. One place, imported wherever a seed is checked."""

TRAIN_SEED_MIN = 10000
EVAL_SEED_MAX = TRAIN_SEED_MIN - 1
