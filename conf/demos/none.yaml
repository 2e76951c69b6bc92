name: none
source: none
path: null
