# --help of every dexrl command: its usage and the groups it reads (the header, set by the command's config
# with ${dexrl.help:...}), then the config as composed. Hydra's default lists every group in conf/.
app_name: ${hydra.job.name}
header: ""
footer: |-
  Powered by Hydra (https://hydra.cc)
  Use --hydra-help to view Hydra specific help
template: |-
  ${hydra.help.header}
  == Config ==
  Override anything in the config (foo.bar=value)

  $CONFIG
  ${hydra.help.footer}
