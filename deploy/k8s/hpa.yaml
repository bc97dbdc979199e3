# CPU is the bottleneck (onnxruntime on the CPU, one batched network call per frame), so scale on it.
# Scale-down is slow so that a replica is not removed between two bursts of render-farm jobs.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: pfnn-locomotion
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: pfnn-locomotion
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 120
