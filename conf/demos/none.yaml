source: none
path: null
