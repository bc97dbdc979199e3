# One-off: download the public PFNN release at the pinned commit into the weights volume, checking every
# file against the sha256 manifest shipped in the package (`pfnn-locomotion weights fetch`).
# The files land in <volume>/data/network/pfnn/...; the Deployment mounts <volume>/data at /weights.
# Needs egress to the upstream host; where there is none, copy a verified copy in instead (deploy/README.md).
apiVersion: batch/v1
kind: Job
metadata:
  name: pfnn-weights-fetch
  namespace: pfnn
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: weights
spec:
  backoffLimit: 2
  ttlSecondsAfterFinished: 3600
  template:
    metadata:
      labels:
        app.kubernetes.io/name: pfnn-locomotion
        app.kubernetes.io/component: weights
    spec:
      restartPolicy: OnFailure
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: fetch
          image: pfnn-locomotion
          args: ["weights", "fetch"]
          env:
            - name: PFNN_CACHE
              value: /target
            # - name: PFNN_WEIGHTS_BASE_URL   # a mirror of the upstream layout (data/..., demo/network/...)
            #   value: http://mirror.internal/pfnn   (then use args: ["weights", "fetch", "--base-url", "$(PFNN_WEIGHTS_BASE_URL)"])
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          resources:
            requests: {cpu: 100m, memory: 256Mi}
            limits: {cpu: "1", memory: 512Mi}
          volumeMounts:
            - name: weights
              mountPath: /target
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: weights
          persistentVolumeClaim:
            claimName: pfnn-weights
        - name: tmp
          emptyDir: {}
