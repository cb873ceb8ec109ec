name: subtree-misuse
cell: cells/test.yaml
tree:
  sequence:
    children:
      - include: subtrees/with_recipe_keys.yaml
        with: {widht: 0.01}
