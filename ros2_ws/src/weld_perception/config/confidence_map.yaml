# written by tools/env.sh python bench/perception.py --fit-confidence (or --fit-boundary: the boundary model only); refit after a detector change
raw:
- 0.005591
- 0.068485
- 0.13916
- 0.172427
- 0.294207
- 0.410248
- 0.490502
- 0.54507
- 0.616279
- 0.722533
- 0.808215
- 0.874837
- 0.927362
- 0.958631
probability:
- 0.0
- 0.025
- 0.1
- 0.2
- 0.293333
- 0.4
- 0.485714
- 0.6
- 0.633333
- 0.745455
- 0.8
- 0.9
- 0.933333
- 1.0
fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives, 1 of them not
  placeable; not the hard set): 508 found answers, 242 right (l2 1.0) (isotonic map
  of the evidence model''s P)'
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
  - 0.146512
  - 0.173773
  - 0.491578
  - 0.026386
  - 1.253937
  - 0.543953
  - 0.69427
  - 0.543307
  - 0.031643
  - 0.455542
  - -4.793709
  scale:
  - 0.140882
  - 0.15563
  - 0.598078
  - 0.127975
  - 0.811145
  - 0.287432
  - 0.292325
  - 0.498121
  - 0.028032
  - 0.439058
  - 0.598983
  weights:
  - -0.562331
  - -0.41917
  - -0.411243
  - -1.858676
  - -0.145808
  - -0.109294
  - 0.719726
  - 0.016894
  - -0.822089
  - -0.297229
  - -0.714888
  bias: -0.552649
  fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives, 1 of them
    not placeable; not the hard set): 508 found answers, 242 right (l2 1.0)'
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
  - 0.416284
  - 0.29609
  - 0.824679
  - 0.445367
  - 0.485579
  - 0.051029
  - 0.671386
  - 0.362864
  - 0.414606
  - 0.4068
  scale:
  - 0.358879
  - 0.163772
  - 0.132779
  - 0.585193
  - 0.227626
  - 0.042832
  - 0.537209
  - 0.2833
  - 0.351385
  - 0.285404
  weights:
  - -0.103801
  - -1.070873
  - -0.178304
  - 0.246063
  - 0.565454
  - -0.6787
  - -0.012617
  - -0.298753
  - 0.115828
  - 0.346656
  bias: -3.491311
  fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives, 1 of them
    not placeable; not the hard set): 1446 boundary candidates on the 443 images the
    boundary search runs on, 89 right (l2 3.0)'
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
  - 0.72445
  - 0.943799
  - 0.540026
  - 0.438133
  - 0.780465
  - 0.868785
  - 0.015512
  - 1.25
  - 0.030878
  - 0.57028
  - 0.371629
  - 0.391377
  scale:
  - 0.093539
  - 0.095044
  - 0.267673
  - 0.303498
  - 0.460592
  - 0.337636
  - 0.092975
  - 0.755962
  - 0.023563
  - 0.470176
  - 0.313837
  - 0.335646
  weights:
  - 1.555759
  - -0.679483
  - 0.477575
  - -0.129845
  - -0.482767
  - 0.361794
  - -1.81041
  - 0.501387
  - -0.087767
  - -0.698972
  - 0.201445
  - -0.147626
  bias: -1.091063
  fitted_on: 'photo-like scenes of seed 1013 (800 seams, 160 negatives, 1 of them
    not placeable; not the hard set): the net search''s contending lines and the lines
    it prefers to the other searches'' on the 636 images where it gives one or the
    other, 724 lines, 267 right (l2 1.0); network trained on 1710 scenes of seed 1012
    (data sha256 0521af097e81)'
