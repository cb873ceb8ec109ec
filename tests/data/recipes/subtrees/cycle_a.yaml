tree:
  sequence:
    children:
      - skill: _test_grip
      - include: cycle_b.yaml
