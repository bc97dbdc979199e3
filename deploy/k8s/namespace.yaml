apiVersion: v1
kind: Namespace
metadata:
  name: pfnn
  labels:
    # the pods satisfy the "restricted" Pod Security Standard; enforce it for the whole namespace
    pod-security.kubernetes.io/enforce: restricted
    pod-security.kubernetes.io/enforce-version: latest
