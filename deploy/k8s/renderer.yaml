# The renderer pool: stateless workers that share the camera streams by rendezvous hashing over
# the pool's liveliness tokens, so pods come and go freely; the autoscaler sizes the pool on CPU.
# Every pod uses the pool's one identity (`renderer`: camera keys only) and its pod name as id.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: renderer
  labels: { app.kubernetes.io/name: renderer, app.kubernetes.io/part-of: mate }
spec:
  replicas: 2
  selector:
    matchLabels: { app.kubernetes.io/name: renderer }
  template:
    metadata:
      labels: { app.kubernetes.io/name: renderer, app.kubernetes.io/part-of: mate }
    spec:
      containers:
        - name: renderer
          image: mate-renderer:release
          args: ["--session", "compose", "--mode", "client",
                 "--zenoh-config", "/tls/client-renderer.json5", "--id", "$(POD_NAME)",
                 "--health-listen", "0.0.0.0:8081"]
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef: { fieldPath: metadata.name }
          ports:
            - { name: health, containerPort: 8081, protocol: TCP }
          # Ready once a Vulkan device opens (the node's GPU, else lavapipe on the CPU); alive
          # while its frame loop turns (mate_mesh::health: stale after 30 s).
          readinessProbe:
            httpGet: { path: /readyz, port: health }
            periodSeconds: 5
          livenessProbe:
            httpGet: { path: /livez, port: health }
            periodSeconds: 10
            failureThreshold: 3
          resources:
            # The autoscaler's utilization is of the CPU request; lavapipe renders on the CPU.
            requests: { cpu: 500m, memory: 256Mi }
            limits: { cpu: "2", memory: 1Gi }
          volumeMounts:
            - { name: tls, mountPath: /tls, readOnly: true }
      volumes:
        # Only this identity's key and certificate, the CA certificate and its config: its own
        # secret (deploy/k8s/secrets.sh), read-only, mode 0400.
        - name: tls
          secret:
            secretName: mate-tls-renderer
            defaultMode: 256 # 0400
            items:
              - { key: ca.crt, path: ca.crt }
              - { key: renderer.crt, path: renderer.crt }
              - { key: renderer.key, path: renderer.key }
              - { key: client-renderer.json5, path: client-renderer.json5 }
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: renderer
  labels: { app.kubernetes.io/part-of: mate }
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: renderer
  minReplicas: 2
  maxReplicas: 16
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: { type: Utilization, averageUtilization: 70 }
  behavior:
    # Removing a worker moves its streams to others: scale in slowly.
    scaleDown:
      stabilizationWindowSeconds: 120
      policies:
        - { type: Pods, value: 1, periodSeconds: 60 }
