# Voluntary disruptions (node drains, cluster upgrades) take at most one replica at a time.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: pfnn-locomotion
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: pfnn-locomotion
      app.kubernetes.io/component: server
