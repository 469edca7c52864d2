# A whole run on one Docker host (or a template for several): the router, the
# SLAM service, the learner and N actors as separate containers, all joined
# through the router. docker compose -f deploy/compose.yaml up --scale actor=4
# For an untrusted network add --zenoh-config with deploy/zenoh/*-auth / *-tls
# files (mounted) to every command.
x-role: &role
  image: curiosity-mapper
  build: { context: .., dockerfile: deploy/Dockerfile }
  restart: on-failure
  environment: { NAMESPACE: lab1 }
services:
  router:
    <<: *role
    command: ["router", "--listen", "tcp/0.0.0.0:7447", "--namespace", "lab1"]
    ports: ["7447:7447"]
  slam:
    <<: *role
    command: ["slam", "--connect", "tcp/router:7447", "--namespace", "lab1", "--service-id", "slam0"]
  learner:
    <<: *role
    # a restarted learner continues from its newest checkpoint
    entrypoint: ["sh", "-c", "exec curiosity-mapper learner --connect tcp/router:7447 --namespace lab1 --out /runs/lab1 $$(ls /runs/lab1/checkpoints/ckpt_*.pt >/dev/null 2>&1 && echo --resume)"]
    volumes: ["runs:/runs"]
  actor:
    <<: *role
    # each replica needs its own id: the hostname is unique per container
    entrypoint: ["sh", "-c", "exec curiosity-mapper actor --connect tcp/router:7447 --namespace lab1 --id $$(hostname) --world env1"]
  # The learned explorer's training (off by default; --profile explorer):
  # train-explorer is its learner and listens itself, the collectors connect
  # to it. docker compose -f deploy/compose.yaml --profile explorer up --scale explorer-actor=4
  explorer-learner:
    <<: *role
    profiles: ["explorer"]
    entrypoint: ["sh", "-c", "exec curiosity-mapper train-explorer --config explorer-rbpf --out /runs/explorer --actors 0 --listen tcp/0.0.0.0:7450 $$(test -f /runs/explorer/config.toml && echo --resume)"]
    restart: "no"  # it ends when the explorer file is written
    volumes: ["runs:/runs"]
  explorer-actor:
    <<: *role
    profiles: ["explorer"]
    entrypoint: ["sh", "-c", "exec curiosity-mapper explorer-actor --connect tcp/explorer-learner:7450 --namespace cm --id $$(hostname)"]
volumes:
  runs: {}
