# A fast run on the 30-second simulated drive (tests, notebooks).
name: short_test
dataset:
  kind: simulated
  scenario: short_test.yaml
