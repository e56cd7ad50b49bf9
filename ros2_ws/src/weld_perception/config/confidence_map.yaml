# written by tools/env.sh python bench/perception.py --fit-confidence (or --fit-boundary: the boundary model only); refit after a detector change
raw:
- 0.007533
- 0.080039
- 0.153822
- 0.190697
- 0.222677
- 0.320274
- 0.398615
- 0.440122
- 0.490925
- 0.527631
- 0.593341
- 0.676056
- 0.760104
- 0.818111
- 0.88
- 0.922823
- 0.946574
probability:
- 0.0
- 0.05
- 0.133333
- 0.2
- 0.28
- 0.3
- 0.4
- 0.428571
- 0.466667
- 0.55
- 0.571429
- 0.693333
- 0.75
- 0.8
- 0.94
- 0.95
- 1.0
fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives and 120 wide-gap
  butt joints of seed 1015, 1 of them not placeable; not the hard set): 607 found
  answers, 296 right (l2 1.0) (isotonic map of the evidence model''s P)'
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
  - 0.159118
  - 0.166234
  - 0.461037
  - 0.024268
  - 1.243822
  - 0.555512
  - 0.703881
  - 0.561779
  - 0.030394
  - 0.429279
  - -4.707415
  scale:
  - 0.157844
  - 0.154434
  - 0.566751
  - 0.124241
  - 0.819766
  - 0.286567
  - 0.286788
  - 0.496169
  - 0.026665
  - 0.419454
  - 0.639118
  weights:
  - -0.741665
  - -0.250835
  - -0.405854
  - -1.954825
  - -0.025931
  - -0.034704
  - 0.627787
  - -0.048375
  - -0.710726
  - -0.275979
  - -0.520581
  bias: -0.462067
  fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives and 120 wide-gap
    butt joints of seed 1015, 1 of them not placeable; not the hard set): 607 found
    answers, 296 right (l2 1.0)'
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
  - 0.42357
  - 0.2918
  - 0.824759
  - 0.433206
  - 0.482746
  - 0.049763
  - 0.662388
  - 0.359437
  - 0.403597
  - 0.40166
  scale:
  - 0.359256
  - 0.162912
  - 0.13334
  - 0.578444
  - 0.221131
  - 0.042395
  - 0.534521
  - 0.275378
  - 0.341772
  - 0.27682
  weights:
  - -0.205711
  - -1.000532
  - -0.130246
  - 0.272917
  - 0.437534
  - -0.449162
  - -0.132358
  - -0.107558
  - 0.020272
  - 0.192119
  bias: -3.388442
  fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives and 120 wide-gap
    butt joints of seed 1015, 1 of them not placeable; not the hard set): 1572 boundary
    candidates on the 483 images the boundary search runs on, 89 right (l2 3.0)'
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
  - 0.707384
  - 0.940002
  - 0.525682
  - 0.442303
  - 0.683388
  - 0.820513
  - 0.023553
  - 1.28356
  - 0.030641
  - 0.562657
  - 0.364529
  - 0.378217
  scale:
  - 0.087662
  - 0.091477
  - 0.28137
  - 0.29581
  - 0.468294
  - 0.38376
  - 0.127202
  - 0.755763
  - 0.023584
  - 0.47915
  - 0.323623
  - 0.334537
  weights:
  - 1.202188
  - -0.337061
  - 0.61681
  - -0.29776
  - -0.555298
  - 0.36383
  - -1.772856
  - 0.39363
  - 0.004725
  - -0.53181
  - -0.27666
  - 0.279499
  bias: -0.87873
  fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives and 120 wide-gap
    butt joints of seed 1015, 1 of them not placeable; not the hard set): the net
    search''s contending lines and the lines it prefers to the other searches'' on
    the 684 images where it gives one or the other, 663 lines, 274 right (l2 1.0);
    network trained on 1950 scenes of seed 1012 (data sha256 df6d803f99f5)'
