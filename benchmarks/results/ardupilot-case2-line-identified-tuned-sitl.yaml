# paper-case2-line.yaml with gains chosen by benchmarks/tune_ardupilot.py
usv_mission: 1
name: paper-case2-line-best
frame: local
origin:
  lat: 63.4389
  lon: 10.399
vessel: cybership2-paper
defaults:
  speed: 5.0
  guidance:
    law: improved-los
    l1: 8.266186224680826
    l2: 0.6755965577594303
    l3: 1.939400253904538
    l4: 27.05125385075664
  control:
    k1: 5.219744610231871
    k2: 17.80001939494715
    k3: 10.222901714051932
  end: stop
legs:
- line:
    from:
    - 0
    - 0
    to:
    - 400
    - 400
start:
  state:
    x: 20
    y: 40
    psi_deg: 0
    u: 0.5
    v: 0
    r: 0
  s0: 0
