# written by tools/env.sh python bench/perception.py --fit-confidence (or --fit-boundary: the boundary model only); refit after a detector change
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
boundary_evidence:
  features:
  - raw
  - b_rms
  - b_frac
  - b_parallel
  - length
  - blob_max
  - blob_asym
  - d_near
  - d_far
  - b_step
  mean:
  - 0.37322
  - 0.329527
  - 0.80551
  - 0.550239
  - 0.531619
  - 0.060242
  - 0.747964
  - 0.371236
  - 0.383963
  - 0.41766
  scale:
  - 0.382899
  - 0.172979
  - 0.138373
  - 0.625313
  - 0.219632
  - 0.047933
  - 0.605223
  - 0.303104
  - 0.306774
  - 0.274745
  weights:
  - 0.174072
  - -0.543658
  - -0.149854
  - 0.372435
  - 0.437585
  - -0.359465
  - -0.294338
  - -0.161722
  - 0.302822
  - 0.11701
  bias: -2.852311
  fitted_on: 'hard set seed 12, training half (even indices) of 240 images: 209 boundary
    candidates on the 67 images the boundary search runs on, 21 right (l2 3.0)'
net_evidence:
  features:
  - n_mean_p
  - n_frac
  - n_length
  - n_rms
  - n_rival
  - n_refined
  - outside
  - ends_inside
  - blob_max
  - blob_asym
  - d_near
  - d_far
  mean:
  - 0.729587
  - 0.94769
  - 0.557528
  - 0.429152
  - 0.770225
  - 0.88287
  - 0.016077
  - 1.225476
  - 0.030186
  - 0.554917
  - 0.37216
  - 0.387216
  scale:
  - 0.091791
  - 0.087315
  - 0.264578
  - 0.294278
  - 0.458573
  - 0.321575
  - 0.095398
  - 0.766499
  - 0.022867
  - 0.451481
  - 0.310878
  - 0.329367
  weights:
  - 1.47307
  - -0.624064
  - 0.460345
  - -0.140823
  - -0.501666
  - 0.356191
  - -1.842518
  - 0.41265
  - -0.137353
  - -0.593741
  - 0.051218
  - -0.026919
  bias: -1.036808
  fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives, 1 of them
    not placeable; not the hard set): the net search''s contending lines and the lines
    it prefers to the other searches'' on the 652 images where it gives one or the
    other, 683 lines, 256 right (l2 1.0); network trained on 1710 scenes of seed 1012
    (data sha256 0521af097e81)'
