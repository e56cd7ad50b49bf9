# written by tools/env.sh python bench/perception.py --fit-confidence (refit after a detector change)
raw:
- 0.084833
- 0.310108
- 0.521528
- 0.694714
- 0.861148
probability:
- 0.0
- 0.2
- 0.6
- 0.8
- 0.909091
fitted_on: 'hard set seed 12, training half (even indices) of 240 images: 62 found
  answers, 34 right (isotonic map of the evidence model''s P)'
evidence:
  features:
  - d_near
  - d_far
  - tex_ratio
  - outside
  - ends_inside
  - length
  - raw
  - line_model
  - blob_max
  - blob_asym
  - width
  mean:
  - 0.124276
  - 0.150368
  - 0.371838
  - 0.010856
  - 1.193548
  - 0.576681
  - 0.672931
  - 0.548387
  - 0.027494
  - 0.393519
  - -4.832644
  scale:
  - 0.12882
  - 0.13706
  - 0.391845
  - 0.050835
  - 0.83933
  - 0.256723
  - 0.278024
  - 0.497653
  - 0.021937
  - 0.343066
  - 0.604876
  weights:
  - -0.833386
  - -0.205099
  - -0.121922
  - -0.777868
  - 0.341923
  - 0.219574
  - 0.459717
  - -0.593111
  - -0.831275
  - -0.140174
  - -0.638517
  bias: 0.195234
  fitted_on: 'hard set seed 12, training half (even indices) of 240 images: 62 found
    answers, 34 right'
