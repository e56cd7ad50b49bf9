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
  - 0.722364
  - 0.936882
  - 0.626811
  - 0.396644
  - 0.341334
  - 0.968421
  - 0.007085
  - 1.157895
  - 0.030431
  - 0.502135
  - 0.303276
  - 0.312173
  scale:
  - 0.092218
  - 0.097057
  - 0.278105
  - 0.199695
  - 0.157675
  - 0.174876
  - 0.026331
  - 0.798891
  - 0.021552
  - 0.419578
  - 0.287602
  - 0.289957
  weights:
  - 1.211721
  - -0.719057
  - 0.157508
  - -0.422253
  - -0.277874
  - 0.038774
  - -1.010263
  - 0.583621
  - -0.503584
  - -0.229617
  - 0.076964
  - -0.067614
  bias: 0.144569
  fitted_on: 'photo-like scenes of seed 1013 (400 seams, 80 negatives; not the hard
    set): the net search''s answers on the 306 images it runs on, 95 found, 53 right
    (l2 1.0); network trained on 1440 scenes of seed 1012 (data sha256 57051cc06163)'
