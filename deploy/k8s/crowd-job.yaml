# An offline crowd job (issue 18): one Indexed Job, one pod per shard. Each pod reads the crowd request from the
# `pfnn-crowd` volume (in/request.json), animates its own shard (JOB_COMPLETION_INDEX, set by Kubernetes) with
# the engine in-process, and writes out/shard-NNNN.pb + .json atomically; a failed pod is replaced by one with
# the same index (backoffLimitPerIndex), which overwrites only its own shard. Shards never split characters
# that can meet (the same code as the Python crowd client), so every shard is independent.
# Applied on its own, not by the kustomization: `kubectl apply -n pfnn -f deploy/k8s/crowd-job.yaml`;
# then merge (deploy/README.md "Offline crowd jobs"). `--shards` must equal `completions`.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: pfnn-crowd
  namespace: pfnn
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: crowd
spec:
  accessModes: ["ReadWriteMany"]     # every shard pod writes its own files into out/
  resources:
    requests:
      storage: 20Gi                  # results: about 23 KB per character-second at 60 fps (binary protobuf)
---
apiVersion: batch/v1
kind: Job
metadata:
  name: pfnn-crowd
  namespace: pfnn
  labels:
    app.kubernetes.io/name: pfnn-locomotion
    app.kubernetes.io/component: crowd
spec:
  completionMode: Indexed
  completions: 3                     # = --shards below
  parallelism: 3
  backoffLimitPerIndex: 3            # a failed pod re-runs its own index, up to 3 times
  maxFailedIndexes: 0                # any index failing for good fails the Job: the merge needs every shard
  podReplacementPolicy: Failed       # a replacement starts once the failed pod is gone (no two writers)
  ttlSecondsAfterFinished: 86400
  template:
    metadata:
      labels:
        app.kubernetes.io/name: pfnn-locomotion
        app.kubernetes.io/component: crowd
    spec:
      restartPolicy: Never           # required by backoffLimitPerIndex: each retry is a new pod, same index
      automountServiceAccountToken: false
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: shard
          image: pfnn-locomotion
          imagePullPolicy: IfNotPresent
          args: ["crowd", "run", "/crowd/in/request.json", "--shards", "3", "--out-dir", "/crowd/out"]
          env:
            - name: PFNN_WEIGHTS
              value: /weights
            - name: PFNN_CACHE
              value: /cache
            - name: PFNN_THREADS     # one onnxruntime thread: results byte-identical to any other sharding
              value: "1"
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "1", memory: 3Gi}   # ~450 MB for the network + ~6 KB per character-frame in flight
          volumeMounts:
            - name: weights
              mountPath: /weights
              readOnly: true
            - name: crowd
              mountPath: /crowd/in
              subPath: in
              readOnly: true
            - name: crowd
              mountPath: /crowd/out
              subPath: out
            - name: cache
              mountPath: /cache
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: weights
          persistentVolumeClaim:
            claimName: pfnn-weights
            readOnly: true
        - name: crowd
          persistentVolumeClaim:
            claimName: pfnn-crowd
        - name: cache
          emptyDir:
            sizeLimit: 1Gi
        - name: tmp
          emptyDir:
            sizeLimit: 256Mi
