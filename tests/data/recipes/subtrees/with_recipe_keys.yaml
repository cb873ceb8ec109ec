name: not-allowed-here
trials: 2
params: {width: 0.03}
tree: {skill: _test_grip, with: {width: $width}}
