name: valid-demo
description: Every node kind once, a sub-tree include with its own params, and $param substitution.
cell: cells/test.yaml
trials: 3
params:
  home: home
  speed: 0.5
  tries: 2
  offsets: [0.0, 0.001, 0.002]
tree:
  sequence:
    name: demo
    children:
      - skill: _test_move
        name: go home
        with: {pose: $home, speed: $speed}
      - retry:
          attempts: $tries
          child: {skill: _test_move, with: {pose: pick, offsets: $offsets}}
      - include: subtrees/approach.yaml
        name: approach twice
        with: {target: $home, width: 0.02}
      - selector:
          name: recover
          memory: false
          children:
            - inverter: {child: {skill: _test_grip}}
            - skill: _test_move
              with: {pose: $$literal}
      - parallel:
          policy: success_on_selected
          selected: [watch]
          children:
            - {skill: _test_grip, name: watch}
            - {skill: _test_move, with: {pose: home}}
