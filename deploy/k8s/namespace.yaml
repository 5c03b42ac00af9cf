# SPDX-License-Identifier: Apache-2.0
apiVersion: v1
kind: Namespace
metadata:
  name: diverlink
  labels:
    app.kubernetes.io/part-of: diverlink
