# demonstrations generated from a released expert: dexrl-demos generate task=... out=...
name: expert
source: file
path: ${oc.env:DEXRL_DATA_DIR,data}/${task.name}-expert-v0.hdf5
