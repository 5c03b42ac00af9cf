# SPDX-License-Identifier: Apache-2.0
#
# diverlink in a cluster: diverlinkd replicas behind Envoy, which routes each
# session id to one replica (docs/deploy.md, "Cluster").
#
#   kubectl apply -k deploy/k8s
#
# Needs Kubernetes >= 1.24 (native gRPC probes) and a CNI that enforces
# NetworkPolicy (diverlinkd.textproto serves plaintext inside the cluster).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

namespace: diverlink

resources:
- namespace.yaml
- diverlinkd.yaml
- envoy-deployment.yaml

# Generated names carry a hash of the content (diverlinkd-config-<hash>), and
# kustomize rewrites the Deployments' volumes to match: editing a config
# file and applying again rolls the pods that use it.
configMapGenerator:
- name: diverlinkd-config
  files:
  - diverlinkd.textproto
- name: envoy-config
  files:
  - envoy.yaml

# The image built from deploy/docker/Dockerfile, pushed to your registry:
#   kustomize edit set image diverlinkd=REGISTRY/diverlinkd:TAG
images:
- name: diverlinkd
  newName: registry.example.com/diverlink/diverlinkd
  newTag: "0.1.0"
