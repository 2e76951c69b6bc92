# the paper's human demonstrations as released with hand_dapg (door is the one available offline)
name: human
source: file
path: ${oc.env:DEXRL_DATA_DIR,../shared/demos/hand_dapg}/${task.name}-v0_demos.pickle
