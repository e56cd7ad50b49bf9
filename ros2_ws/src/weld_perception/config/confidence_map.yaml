# written by tools/env.sh python bench/perception.py --fit-confidence (refit after a detector change)
raw:
- 0.057549
- 0.279509
- 0.489305
- 0.760117
- 0.949437
probability:
- 0.2
- 0.4
- 0.5
- 0.6
- 0.647059
fitted_on: 'hard set seed 12, training half (even indices) of 240 images: 62 found
  answers'
