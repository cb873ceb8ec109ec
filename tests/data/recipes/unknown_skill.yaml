name: unknown-skill
cell: cells/test.yaml
tree:
  sequence:
    children:
      - skill: _test_mvoe
        with: {pose: home}
