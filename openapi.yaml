openapi: 3.1.0
info:
  title: IMoS motion synthesis
  description: 'Synthesises full-body human motion handling a hand-held object, driven by an intent

    ("drink" + "mug"), after IMoS (Ghosh et al., Eurographics 2023), on CPU with open assets

    (the Anny body model). Output: JSON (joint rotations, root and object trajectories) or glTF

    (skinned body, one animation per sample, the animated object).


    **Conventions.** glTF''s frame: right-handed, +Y up, metres, the character facing +Z, its left at

    +X. Rotations are unit quaternions `[x, y, z, w]`, local to the parent joint (node-local rotation

    = bind rotation composed with the motion''s rotation, exactly what the glTF animates).


    **Limits.** keyframes 2-60, fps 1-120, num_samples 1-16, num_samples x keyframes <= 240,

    frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES (1000 by default; frames = floor((keyframes - 1) x

    fps / keyframe_fps) + 1; an FBX file <= 600), object_position within reach, request bodies <= IMOS_MAX_BODY_BYTES

    (16 KiB by default; 413 above). The combined limits give 422 with the limit in `details[].type`

    (work_limit, output_limit, position_reach).


    **Load.** Generation runs on a fixed set of workers behind a bounded queue: when the queue is

    full, or a request could not start before its deadline (IMOS_DEADLINE_S, 10 s), the answer is

    503 with Retry-After at once. /healthz, /readyz and /metrics never wait on generation. HEAD is

    served on every GET route.


    **Errors** are JSON (`ErrorResponse`): what was wrong and what is accepted, with the nearest

    valid names for an unknown intent or object; a body that is not JSON at all gets 400.

    '
  version: 0.1.0
paths:
  /v1/motions/stream:
    post:
      tags:
      - motions
      summary: Synthesise a motion, streamed frame by frame (NDJSON)
      description: 'The body of POST /v1/motions; the motion comes as newline-delimited JSON while it
        is made:

        a header line, one line per output frame as soon as the keyframes on either side of it exist

        (the grasp frame first), and a closing line with the links to the stored motion. Refusals

        (503 + Retry-After) and invalid requests (422) are answered before anything is streamed. A

        client that disconnects stops the generation. `format` and `include_mesh` are ignored.'
      operationId: stream_motion_v1_motions_stream_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MotionCreate'
        required: true
      responses:
        '200':
          description: 'newline-delimited JSON (application/x-ndjson), one message a line: a `header`,
            a `frame` per output frame as soon as it exists (the grasp frame first), then `end` with the
            links to the stored motion, or `error` if the generation fails after the header. Headers X-Motion-Id
            and X-Motion-Seed name the motion.'
          content:
            application/x-ndjson:
              schema:
                oneOf:
                - $ref: '#/components/schemas/StreamHeaderMessage'
                - $ref: '#/components/schemas/StreamFrameMessage'
                - $ref: '#/components/schemas/StreamEndMessage'
        '400':
          description: the body is not well-formed JSON (error malformed_json)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '415':
          description: the body is not sent as application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions:
    post:
      tags:
      - motions
      summary: Synthesise a motion (JSON or glTF)
      description: 'Synthesise full-body motion handling `object` with `intent`, for the body `shape`.


        The format is `format` when given, else the best match of the Accept header

        (`application/json`, `model/gltf-binary`, `model/gltf+json`), else JSON. The same request,

        seed and model always give the same motion and the same `id`; fetch it again with

        `GET /v1/motions/{id}` (JSON) or `GET /v1/motions/{id}.glb`.'
      operationId: create_motion_v1_motions_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MotionCreate'
        required: true
      responses:
        '200':
          description: the motion; headers X-Motion-Id and X-Motion-Seed name it (also for glTF), Server-Timing
            gives the stages
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MotionResponse'
            model/gltf-binary:
              schema:
                type: string
                format: binary
              description: 'glb: skinned body (or skeleton), one animation per sample, the object'
            model/gltf+json:
              schema:
                type: object
              description: glTF JSON with the buffer embedded
            application/vnd.autodesk.fbx:
              schema:
                type: string
                format: binary
              description: 'binary FBX: the rig with a prop bone, the skinned body (unless include_mesh
                is false) and the object bound to the prop, one take per sample, at fps'
            application/x-bvh:
              schema:
                type: string
              description: 'BVH text: the skeleton and a prop joint (the object''s pose), one sample,
                metres, +Y up'
        '400':
          description: the body is not well-formed JSON (error malformed_json)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '415':
          description: the body is not sent as application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions.glb:
    get:
      tags:
      - motions
      summary: The motion for a query, as glb (a plain cacheable URL with ETag)
      description: Same parameters as POST /v1/motions, in the query string (shape by phenotype name,
        object_position as x,y,z); seed defaults to 0 so the URL names one motion. Sends ETag and Cache-Control;
        If-None-Match gives 304.
      operationId: get_motion_by_query_glb_v1_motions_glb_get
      parameters:
      - name: intent
        in: query
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
          examples:
          - drink
          anyOf:
          - type: string
            enum:
            - pass
            - offhand
            - lift
            - inspect
            - drink
            - pour
            - toast
            - eat
            - peel
            - brush
            - squeeze
            - see
            - takepicture
            - browse
            - wear
            - clean
            - call
            - play
            - fly
            - 'on'
            - cook
            - chop
            - use
            - staple
            - stamp
            - screw
            - shake
            - open
            - set
          - type: string
            minLength: 1
            maxLength: 64
          title: Intent
        description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
      - name: object
        in: query
        required: true
        schema:
          type: string
          maxLength: 64
          description: an object name, or an uploaded object's id
          examples:
          - mug
          anyOf:
          - type: string
            enum:
            - airplane
            - alarmclock
            - apple
            - banana
            - binoculars
            - bowl
            - camera
            - cubelarge
            - cubemedium
            - cubesmall
            - cup
            - cylinderlarge
            - cylindermedium
            - cylindersmall
            - doorknob
            - duck
            - elephant
            - eyeglasses
            - flashlight
            - flute
            - fryingpan
            - gamecontroller
            - hammer
            - hand
            - headphones
            - knife
            - lightbulb
            - mouse
            - mug
            - phone
            - piggybank
            - pyramidlarge
            - pyramidmedium
            - pyramidsmall
            - scissors
            - spherelarge
            - spheremedium
            - spheresmall
            - stamp
            - stanfordbunny
            - stapler
            - teapot
            - toothbrush
            - toothpaste
            - toruslarge
            - torusmedium
            - torussmall
            - train
            - watch
            - waterbottle
            - wineglass
          - type: string
            pattern: ^obj_[0-9a-f]{24}$
          title: Object
        description: an object name, or an uploaded object's id
      - name: seed
        in: query
        required: false
        schema:
          type: integer
          maximum: 2147483647
          minimum: 0
          description: random seed (0 when left out, so the URL is cacheable)
          default: 0
          title: Seed
        description: random seed (0 when left out, so the URL is cacheable)
      - name: num_samples
        in: query
        required: false
        schema:
          type: integer
          maximum: 16
          minimum: 1
          description: independent samples (animations)
          default: 1
          title: Num Samples
        description: independent samples (animations)
      - name: keyframes
        in: query
        required: false
        schema:
          type: integer
          maximum: 60
          minimum: 2
          default: 15
          title: Keyframes
      - name: fps
        in: query
        required: false
        schema:
          type: number
          maximum: 120.0
          minimum: 1.0
          default: 30.0
          title: Fps
      - name: hands
        in: query
        required: false
        schema:
          enum:
          - auto
          - left
          - right
          - both
          type: string
          default: auto
          title: Hands
      - name: in_place
        in: query
        required: false
        schema:
          type: boolean
          description: remove the root's horizontal translation
          default: false
          title: In Place
        description: remove the root's horizontal translation
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      - name: object_position
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 100
            pattern: ^-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?)$
          - type: 'null'
          description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
            must be within reach
          title: Object Position
        description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
          must be within reach
      - name: gender
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 female .. 1 male
          title: Gender
        description: 0 female .. 1 male
      - name: age
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 child .. 0.5 adult (25) .. 1 old (90)
          title: Age
        description: 0 child .. 0.5 adult (25) .. 1 old (90)
      - name: muscle
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1
          title: Muscle
        description: 0 .. 1
      - name: weight
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 thin .. 1 heavy
          title: Weight
        description: 0 thin .. 1 heavy
      - name: height
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 short .. 1 tall
          title: Height
        description: 0 short .. 1 tall
      - name: proportions
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1 (idealised proportions)
          title: Proportions
        description: 0 .. 1 (idealised proportions)
      responses:
        '200':
          description: Successful Response
          content:
            model/gltf-binary:
              schema:
                type: string
                format: binary
              description: 'glb: skinned body (or skeleton), one animation per sample, the object'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions.gltf:
    get:
      tags:
      - motions
      summary: The motion for a query, as gltf (a plain cacheable URL with ETag)
      description: Same parameters as POST /v1/motions, in the query string (shape by phenotype name,
        object_position as x,y,z); seed defaults to 0 so the URL names one motion. Sends ETag and Cache-Control;
        If-None-Match gives 304.
      operationId: get_motion_by_query_gltf_v1_motions_gltf_get
      parameters:
      - name: intent
        in: query
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
          examples:
          - drink
          anyOf:
          - type: string
            enum:
            - pass
            - offhand
            - lift
            - inspect
            - drink
            - pour
            - toast
            - eat
            - peel
            - brush
            - squeeze
            - see
            - takepicture
            - browse
            - wear
            - clean
            - call
            - play
            - fly
            - 'on'
            - cook
            - chop
            - use
            - staple
            - stamp
            - screw
            - shake
            - open
            - set
          - type: string
            minLength: 1
            maxLength: 64
          title: Intent
        description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
      - name: object
        in: query
        required: true
        schema:
          type: string
          maxLength: 64
          description: an object name, or an uploaded object's id
          examples:
          - mug
          anyOf:
          - type: string
            enum:
            - airplane
            - alarmclock
            - apple
            - banana
            - binoculars
            - bowl
            - camera
            - cubelarge
            - cubemedium
            - cubesmall
            - cup
            - cylinderlarge
            - cylindermedium
            - cylindersmall
            - doorknob
            - duck
            - elephant
            - eyeglasses
            - flashlight
            - flute
            - fryingpan
            - gamecontroller
            - hammer
            - hand
            - headphones
            - knife
            - lightbulb
            - mouse
            - mug
            - phone
            - piggybank
            - pyramidlarge
            - pyramidmedium
            - pyramidsmall
            - scissors
            - spherelarge
            - spheremedium
            - spheresmall
            - stamp
            - stanfordbunny
            - stapler
            - teapot
            - toothbrush
            - toothpaste
            - toruslarge
            - torusmedium
            - torussmall
            - train
            - watch
            - waterbottle
            - wineglass
          - type: string
            pattern: ^obj_[0-9a-f]{24}$
          title: Object
        description: an object name, or an uploaded object's id
      - name: seed
        in: query
        required: false
        schema:
          type: integer
          maximum: 2147483647
          minimum: 0
          description: random seed (0 when left out, so the URL is cacheable)
          default: 0
          title: Seed
        description: random seed (0 when left out, so the URL is cacheable)
      - name: num_samples
        in: query
        required: false
        schema:
          type: integer
          maximum: 16
          minimum: 1
          description: independent samples (animations)
          default: 1
          title: Num Samples
        description: independent samples (animations)
      - name: keyframes
        in: query
        required: false
        schema:
          type: integer
          maximum: 60
          minimum: 2
          default: 15
          title: Keyframes
      - name: fps
        in: query
        required: false
        schema:
          type: number
          maximum: 120.0
          minimum: 1.0
          default: 30.0
          title: Fps
      - name: hands
        in: query
        required: false
        schema:
          enum:
          - auto
          - left
          - right
          - both
          type: string
          default: auto
          title: Hands
      - name: in_place
        in: query
        required: false
        schema:
          type: boolean
          description: remove the root's horizontal translation
          default: false
          title: In Place
        description: remove the root's horizontal translation
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      - name: object_position
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 100
            pattern: ^-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?)$
          - type: 'null'
          description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
            must be within reach
          title: Object Position
        description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
          must be within reach
      - name: gender
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 female .. 1 male
          title: Gender
        description: 0 female .. 1 male
      - name: age
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 child .. 0.5 adult (25) .. 1 old (90)
          title: Age
        description: 0 child .. 0.5 adult (25) .. 1 old (90)
      - name: muscle
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1
          title: Muscle
        description: 0 .. 1
      - name: weight
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 thin .. 1 heavy
          title: Weight
        description: 0 thin .. 1 heavy
      - name: height
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 short .. 1 tall
          title: Height
        description: 0 short .. 1 tall
      - name: proportions
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1 (idealised proportions)
          title: Proportions
        description: 0 .. 1 (idealised proportions)
      responses:
        '200':
          description: Successful Response
          content:
            model/gltf+json:
              schema:
                type: object
              description: glTF JSON with the buffer embedded
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions.fbx:
    get:
      tags:
      - motions
      summary: The motion for a query, as fbx (a plain cacheable URL with ETag)
      description: Same parameters as POST /v1/motions, in the query string (shape by phenotype name,
        object_position as x,y,z); seed defaults to 0 so the URL names one motion. Sends ETag and Cache-Control;
        If-None-Match gives 304.
      operationId: get_motion_by_query_fbx_v1_motions_fbx_get
      parameters:
      - name: intent
        in: query
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
          examples:
          - drink
          anyOf:
          - type: string
            enum:
            - pass
            - offhand
            - lift
            - inspect
            - drink
            - pour
            - toast
            - eat
            - peel
            - brush
            - squeeze
            - see
            - takepicture
            - browse
            - wear
            - clean
            - call
            - play
            - fly
            - 'on'
            - cook
            - chop
            - use
            - staple
            - stamp
            - screw
            - shake
            - open
            - set
          - type: string
            minLength: 1
            maxLength: 64
          title: Intent
        description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
      - name: object
        in: query
        required: true
        schema:
          type: string
          maxLength: 64
          description: an object name, or an uploaded object's id
          examples:
          - mug
          anyOf:
          - type: string
            enum:
            - airplane
            - alarmclock
            - apple
            - banana
            - binoculars
            - bowl
            - camera
            - cubelarge
            - cubemedium
            - cubesmall
            - cup
            - cylinderlarge
            - cylindermedium
            - cylindersmall
            - doorknob
            - duck
            - elephant
            - eyeglasses
            - flashlight
            - flute
            - fryingpan
            - gamecontroller
            - hammer
            - hand
            - headphones
            - knife
            - lightbulb
            - mouse
            - mug
            - phone
            - piggybank
            - pyramidlarge
            - pyramidmedium
            - pyramidsmall
            - scissors
            - spherelarge
            - spheremedium
            - spheresmall
            - stamp
            - stanfordbunny
            - stapler
            - teapot
            - toothbrush
            - toothpaste
            - toruslarge
            - torusmedium
            - torussmall
            - train
            - watch
            - waterbottle
            - wineglass
          - type: string
            pattern: ^obj_[0-9a-f]{24}$
          title: Object
        description: an object name, or an uploaded object's id
      - name: seed
        in: query
        required: false
        schema:
          type: integer
          maximum: 2147483647
          minimum: 0
          description: random seed (0 when left out, so the URL is cacheable)
          default: 0
          title: Seed
        description: random seed (0 when left out, so the URL is cacheable)
      - name: num_samples
        in: query
        required: false
        schema:
          type: integer
          maximum: 16
          minimum: 1
          description: independent samples (animations)
          default: 1
          title: Num Samples
        description: independent samples (animations)
      - name: keyframes
        in: query
        required: false
        schema:
          type: integer
          maximum: 60
          minimum: 2
          default: 15
          title: Keyframes
      - name: fps
        in: query
        required: false
        schema:
          type: number
          maximum: 120.0
          minimum: 1.0
          default: 30.0
          title: Fps
      - name: hands
        in: query
        required: false
        schema:
          enum:
          - auto
          - left
          - right
          - both
          type: string
          default: auto
          title: Hands
      - name: in_place
        in: query
        required: false
        schema:
          type: boolean
          description: remove the root's horizontal translation
          default: false
          title: In Place
        description: remove the root's horizontal translation
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      - name: object_position
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 100
            pattern: ^-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?)$
          - type: 'null'
          description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
            must be within reach
          title: Object Position
        description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
          must be within reach
      - name: gender
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 female .. 1 male
          title: Gender
        description: 0 female .. 1 male
      - name: age
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 child .. 0.5 adult (25) .. 1 old (90)
          title: Age
        description: 0 child .. 0.5 adult (25) .. 1 old (90)
      - name: muscle
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1
          title: Muscle
        description: 0 .. 1
      - name: weight
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 thin .. 1 heavy
          title: Weight
        description: 0 thin .. 1 heavy
      - name: height
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 short .. 1 tall
          title: Height
        description: 0 short .. 1 tall
      - name: proportions
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1 (idealised proportions)
          title: Proportions
        description: 0 .. 1 (idealised proportions)
      responses:
        '200':
          description: Successful Response
          content:
            application/vnd.autodesk.fbx:
              schema:
                type: string
                format: binary
              description: 'binary FBX: the rig with a prop bone, the skinned body (unless include_mesh
                is false) and the object bound to the prop, one take per sample, at fps'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions.bvh:
    get:
      tags:
      - motions
      summary: The motion for a query, as bvh (a plain cacheable URL with ETag)
      description: Same parameters as POST /v1/motions, in the query string (shape by phenotype name,
        object_position as x,y,z); seed defaults to 0 so the URL names one motion. Sends ETag and Cache-Control;
        If-None-Match gives 304.
      operationId: get_motion_by_query_bvh_v1_motions_bvh_get
      parameters:
      - name: intent
        in: query
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
          examples:
          - drink
          anyOf:
          - type: string
            enum:
            - pass
            - offhand
            - lift
            - inspect
            - drink
            - pour
            - toast
            - eat
            - peel
            - brush
            - squeeze
            - see
            - takepicture
            - browse
            - wear
            - clean
            - call
            - play
            - fly
            - 'on'
            - cook
            - chop
            - use
            - staple
            - stamp
            - screw
            - shake
            - open
            - set
          - type: string
            minLength: 1
            maxLength: 64
          title: Intent
        description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
      - name: object
        in: query
        required: true
        schema:
          type: string
          maxLength: 64
          description: an object name, or an uploaded object's id
          examples:
          - mug
          anyOf:
          - type: string
            enum:
            - airplane
            - alarmclock
            - apple
            - banana
            - binoculars
            - bowl
            - camera
            - cubelarge
            - cubemedium
            - cubesmall
            - cup
            - cylinderlarge
            - cylindermedium
            - cylindersmall
            - doorknob
            - duck
            - elephant
            - eyeglasses
            - flashlight
            - flute
            - fryingpan
            - gamecontroller
            - hammer
            - hand
            - headphones
            - knife
            - lightbulb
            - mouse
            - mug
            - phone
            - piggybank
            - pyramidlarge
            - pyramidmedium
            - pyramidsmall
            - scissors
            - spherelarge
            - spheremedium
            - spheresmall
            - stamp
            - stanfordbunny
            - stapler
            - teapot
            - toothbrush
            - toothpaste
            - toruslarge
            - torusmedium
            - torussmall
            - train
            - watch
            - waterbottle
            - wineglass
          - type: string
            pattern: ^obj_[0-9a-f]{24}$
          title: Object
        description: an object name, or an uploaded object's id
      - name: seed
        in: query
        required: false
        schema:
          type: integer
          maximum: 2147483647
          minimum: 0
          description: random seed (0 when left out, so the URL is cacheable)
          default: 0
          title: Seed
        description: random seed (0 when left out, so the URL is cacheable)
      - name: num_samples
        in: query
        required: false
        schema:
          type: integer
          maximum: 16
          minimum: 1
          description: independent samples (animations)
          default: 1
          title: Num Samples
        description: independent samples (animations)
      - name: keyframes
        in: query
        required: false
        schema:
          type: integer
          maximum: 60
          minimum: 2
          default: 15
          title: Keyframes
      - name: fps
        in: query
        required: false
        schema:
          type: number
          maximum: 120.0
          minimum: 1.0
          default: 30.0
          title: Fps
      - name: hands
        in: query
        required: false
        schema:
          enum:
          - auto
          - left
          - right
          - both
          type: string
          default: auto
          title: Hands
      - name: in_place
        in: query
        required: false
        schema:
          type: boolean
          description: remove the root's horizontal translation
          default: false
          title: In Place
        description: remove the root's horizontal translation
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      - name: object_position
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 100
            pattern: ^-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?)$
          - type: 'null'
          description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
            must be within reach
          title: Object Position
        description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
          must be within reach
      - name: gender
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 female .. 1 male
          title: Gender
        description: 0 female .. 1 male
      - name: age
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 child .. 0.5 adult (25) .. 1 old (90)
          title: Age
        description: 0 child .. 0.5 adult (25) .. 1 old (90)
      - name: muscle
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1
          title: Muscle
        description: 0 .. 1
      - name: weight
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 thin .. 1 heavy
          title: Weight
        description: 0 thin .. 1 heavy
      - name: height
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 short .. 1 tall
          title: Height
        description: 0 short .. 1 tall
      - name: proportions
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1 (idealised proportions)
          title: Proportions
        description: 0 .. 1 (idealised proportions)
      responses:
        '200':
          description: Successful Response
          content:
            application/x-bvh:
              schema:
                type: string
              description: 'BVH text: the skeleton and a prop joint (the object''s pose), one sample,
                metres, +Y up'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions.json:
    get:
      tags:
      - motions
      summary: The motion for a query, as json (a plain cacheable URL with ETag)
      description: Same parameters as POST /v1/motions, in the query string (shape by phenotype name,
        object_position as x,y,z); seed defaults to 0 so the URL names one motion. Sends ETag and Cache-Control;
        If-None-Match gives 304.
      operationId: get_motion_by_query_json_v1_motions_json_get
      parameters:
      - name: intent
        in: query
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
          examples:
          - drink
          anyOf:
          - type: string
            enum:
            - pass
            - offhand
            - lift
            - inspect
            - drink
            - pour
            - toast
            - eat
            - peel
            - brush
            - squeeze
            - see
            - takepicture
            - browse
            - wear
            - clean
            - call
            - play
            - fly
            - 'on'
            - cook
            - chop
            - use
            - staple
            - stamp
            - screw
            - shake
            - open
            - set
          - type: string
            minLength: 1
            maxLength: 64
          title: Intent
        description: an intent word, or free text resolved to the nearest intent (as in POST /v1/motions)
      - name: object
        in: query
        required: true
        schema:
          type: string
          maxLength: 64
          description: an object name, or an uploaded object's id
          examples:
          - mug
          anyOf:
          - type: string
            enum:
            - airplane
            - alarmclock
            - apple
            - banana
            - binoculars
            - bowl
            - camera
            - cubelarge
            - cubemedium
            - cubesmall
            - cup
            - cylinderlarge
            - cylindermedium
            - cylindersmall
            - doorknob
            - duck
            - elephant
            - eyeglasses
            - flashlight
            - flute
            - fryingpan
            - gamecontroller
            - hammer
            - hand
            - headphones
            - knife
            - lightbulb
            - mouse
            - mug
            - phone
            - piggybank
            - pyramidlarge
            - pyramidmedium
            - pyramidsmall
            - scissors
            - spherelarge
            - spheremedium
            - spheresmall
            - stamp
            - stanfordbunny
            - stapler
            - teapot
            - toothbrush
            - toothpaste
            - toruslarge
            - torusmedium
            - torussmall
            - train
            - watch
            - waterbottle
            - wineglass
          - type: string
            pattern: ^obj_[0-9a-f]{24}$
          title: Object
        description: an object name, or an uploaded object's id
      - name: seed
        in: query
        required: false
        schema:
          type: integer
          maximum: 2147483647
          minimum: 0
          description: random seed (0 when left out, so the URL is cacheable)
          default: 0
          title: Seed
        description: random seed (0 when left out, so the URL is cacheable)
      - name: num_samples
        in: query
        required: false
        schema:
          type: integer
          maximum: 16
          minimum: 1
          description: independent samples (animations)
          default: 1
          title: Num Samples
        description: independent samples (animations)
      - name: keyframes
        in: query
        required: false
        schema:
          type: integer
          maximum: 60
          minimum: 2
          default: 15
          title: Keyframes
      - name: fps
        in: query
        required: false
        schema:
          type: number
          maximum: 120.0
          minimum: 1.0
          default: 30.0
          title: Fps
      - name: hands
        in: query
        required: false
        schema:
          enum:
          - auto
          - left
          - right
          - both
          type: string
          default: auto
          title: Hands
      - name: in_place
        in: query
        required: false
        schema:
          type: boolean
          description: remove the root's horizontal translation
          default: false
          title: In Place
        description: remove the root's horizontal translation
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      - name: object_position
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 100
            pattern: ^-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?),-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?)$
          - type: 'null'
          description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
            must be within reach
          title: Object Position
        description: x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), each in [-2.5, 2.5];
          must be within reach
      - name: gender
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 female .. 1 male
          title: Gender
        description: 0 female .. 1 male
      - name: age
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 child .. 0.5 adult (25) .. 1 old (90)
          title: Age
        description: 0 child .. 0.5 adult (25) .. 1 old (90)
      - name: muscle
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1
          title: Muscle
        description: 0 .. 1
      - name: weight
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 thin .. 1 heavy
          title: Weight
        description: 0 thin .. 1 heavy
      - name: height
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 short .. 1 tall
          title: Height
        description: 0 short .. 1 tall
      - name: proportions
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1
            minimum: 0
          - type: 'null'
          description: 0 .. 1 (idealised proportions)
          title: Proportions
        description: 0 .. 1 (idealised proportions)
      responses:
        '200':
          description: Successful Response
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions/{motion_id}.glb:
    get:
      tags:
      - motions
      summary: A generated motion by id, as glb (regenerated if it left the store)
      operationId: get_motion_glb_v1_motions__motion_id__glb_get
      parameters:
      - name: motion_id
        in: path
        required: true
        schema:
          type: string
          description: a motion id (32 hex digits) from POST /v1/motions
          examples:
          - '00000000000000000000000000000000'
          pattern: ^[0-9a-f]{32}$
          title: Motion Id
        description: a motion id (32 hex digits) from POST /v1/motions
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      responses:
        '200':
          description: Successful Response
          content:
            model/gltf-binary:
              schema:
                type: string
                format: binary
              description: 'glb: skinned body (or skeleton), one animation per sample, the object'
        '404':
          description: 'unknown motion id (If-None-Match too: a 304 only for an id this server knows)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '410':
          description: made by another model and no longer stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions/{motion_id}.gltf:
    get:
      tags:
      - motions
      summary: A generated motion by id, as gltf (regenerated if it left the store)
      operationId: get_motion_gltf_v1_motions__motion_id__gltf_get
      parameters:
      - name: motion_id
        in: path
        required: true
        schema:
          type: string
          description: a motion id (32 hex digits) from POST /v1/motions
          examples:
          - '00000000000000000000000000000000'
          pattern: ^[0-9a-f]{32}$
          title: Motion Id
        description: a motion id (32 hex digits) from POST /v1/motions
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      responses:
        '200':
          description: Successful Response
          content:
            model/gltf+json:
              schema:
                type: object
              description: glTF JSON with the buffer embedded
        '404':
          description: 'unknown motion id (If-None-Match too: a 304 only for an id this server knows)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '410':
          description: made by another model and no longer stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions/{motion_id}.fbx:
    get:
      tags:
      - motions
      summary: A generated motion by id, as fbx (regenerated if it left the store)
      operationId: get_motion_fbx_v1_motions__motion_id__fbx_get
      parameters:
      - name: motion_id
        in: path
        required: true
        schema:
          type: string
          description: a motion id (32 hex digits) from POST /v1/motions
          examples:
          - '00000000000000000000000000000000'
          pattern: ^[0-9a-f]{32}$
          title: Motion Id
        description: a motion id (32 hex digits) from POST /v1/motions
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      responses:
        '200':
          description: Successful Response
          content:
            application/vnd.autodesk.fbx:
              schema:
                type: string
                format: binary
              description: 'binary FBX: the rig with a prop bone, the skinned body (unless include_mesh
                is false) and the object bound to the prop, one take per sample, at fps'
        '404':
          description: 'unknown motion id (If-None-Match too: a 304 only for an id this server knows)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '410':
          description: made by another model and no longer stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions/{motion_id}.bvh:
    get:
      tags:
      - motions
      summary: A generated motion by id, as bvh (regenerated if it left the store)
      operationId: get_motion_bvh_v1_motions__motion_id__bvh_get
      parameters:
      - name: motion_id
        in: path
        required: true
        schema:
          type: string
          description: a motion id (32 hex digits) from POST /v1/motions
          examples:
          - '00000000000000000000000000000000'
          pattern: ^[0-9a-f]{32}$
          title: Motion Id
        description: a motion id (32 hex digits) from POST /v1/motions
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      responses:
        '200':
          description: Successful Response
          content:
            application/x-bvh:
              schema:
                type: string
              description: 'BVH text: the skeleton and a prop joint (the object''s pose), one sample,
                metres, +Y up'
        '404':
          description: 'unknown motion id (If-None-Match too: a 304 only for an id this server knows)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '410':
          description: made by another model and no longer stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions/{motion_id}.json:
    get:
      tags:
      - motions
      summary: A generated motion by id, as json (regenerated if it left the store)
      operationId: get_motion_json_v1_motions__motion_id__json_get
      parameters:
      - name: motion_id
        in: path
        required: true
        schema:
          type: string
          description: a motion id (32 hex digits) from POST /v1/motions
          examples:
          - '00000000000000000000000000000000'
          pattern: ^[0-9a-f]{32}$
          title: Motion Id
        description: a motion id (32 hex digits) from POST /v1/motions
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
          title: Include Mesh
        description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      - name: skeleton
        in: query
        required: false
        schema:
          enum:
          - game_engine
          - mixamo
          type: string
          description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
            names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
          title: Skeleton
        description: 'glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin
          names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
      - name: sample
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
          exclusiveMaximum: 16
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
          title: Sample
        description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
      responses:
        '200':
          description: Successful Response
        '404':
          description: 'unknown motion id (If-None-Match too: a 304 only for an id this server knows)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '410':
          description: made by another model and no longer stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/motions/{motion_id}:
    get:
      tags:
      - motions
      summary: A generated motion by id (JSON; glTF by the Accept header)
      operationId: get_motion_v1_motions__motion_id__get
      parameters:
      - name: motion_id
        in: path
        required: true
        schema:
          type: string
          description: a motion id (32 hex digits) from POST /v1/motions
          examples:
          - '00000000000000000000000000000000'
          pattern: ^[0-9a-f]{32}$
          title: Motion Id
        description: a motion id (32 hex digits) from POST /v1/motions
      - name: include_mesh
        in: query
        required: false
        schema:
          type: boolean
          description: 'glTF: the skinned body mesh'
          default: true
          title: Include Mesh
        description: 'glTF: the skinned body mesh'
      - name: include_positions
        in: query
        required: false
        schema:
          type: boolean
          description: 'JSON: world joint positions per frame'
          default: false
          title: Include Positions
        description: 'JSON: world joint positions per frame'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MotionResponse'
            model/gltf-binary:
              schema:
                type: string
                format: binary
              description: 'glb: skinned body (or skeleton), one animation per sample, the object'
            model/gltf+json:
              schema:
                type: object
              description: glTF JSON with the buffer embedded
            application/vnd.autodesk.fbx:
              schema:
                type: string
                format: binary
              description: 'binary FBX: the rig with a prop bone, the skinned body (unless include_mesh
                is false) and the object bound to the prop, one take per sample, at fps'
            application/x-bvh:
              schema:
                type: string
              description: 'BVH text: the skeleton and a prop joint (the object''s pose), one sample,
                metres, +Y up'
        '404':
          description: 'unknown motion id (If-None-Match too: a 304 only for an id this server knows)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '410':
          description: made by another model and no longer stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '304':
          description: not modified
        '406':
          description: the Accept header names no format this endpoint serves
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'invalid request: what was wrong and what is accepted (nearest valid names for
            an unknown intent or object). Also for a schema-valid request over a combined limit (details[].type):
            work_limit (num_samples x keyframes <= 240), output_limit (frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES;
            <= 600 for fbx), position_reach (object_position out of reach for the body shape), unknown_uploaded_object
            (an upload id with no uploaded object: never uploaded, or evicted), sample_range (bvh: sample
            below num_samples), chain_limit (segments: a segment''s keyframes taken from the request''s
            over the segment limit, or the chain over its keyframe limit), chain_hands (an offhand segment
            in a chain that holds the object with both hands), chain_place (place anywhere but as the
            last segment after another); and for free text near no intent: intent_unresolved (details[].nearest
            and details[].scores: the nearest intents and their cosine similarity)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '500':
          description: a generation worker failed (a fault, never bad input)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '501':
          description: 'format fbx on a server without Blender''s Python module (error fbx_unavailable;
            the message says how to install it: `make blender`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          headers:
            Retry-After:
              description: seconds to wait before retrying
              schema:
                type: integer
          description: 'not ready (the model is loading or failed to load), or shed: the queue is full
            (error overloaded) or the request could not start before its deadline (error deadline); always
            with Retry-After'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /v1/vocabulary:
    get:
      tags:
      - vocabulary
      summary: Intents, objects (sizes, grasp types, one- or two-handed), body shape parameters, limits
      operationId: get_vocabulary_v1_vocabulary_get
      responses:
        '200':
          description: Successful Response
  /v1/objects/{name}.glb:
    get:
      tags:
      - vocabulary
      summary: An object's mesh (glb)
      operationId: get_object_mesh_v1_objects__name__glb_get
      parameters:
      - name: name
        in: path
        required: true
        schema:
          type: string
          maxLength: 64
          examples:
          - mug
          anyOf:
          - type: string
            enum:
            - airplane
            - alarmclock
            - apple
            - banana
            - binoculars
            - bowl
            - camera
            - cubelarge
            - cubemedium
            - cubesmall
            - cup
            - cylinderlarge
            - cylindermedium
            - cylindersmall
            - doorknob
            - duck
            - elephant
            - eyeglasses
            - flashlight
            - flute
            - fryingpan
            - gamecontroller
            - hammer
            - hand
            - headphones
            - knife
            - lightbulb
            - mouse
            - mug
            - phone
            - piggybank
            - pyramidlarge
            - pyramidmedium
            - pyramidsmall
            - scissors
            - spherelarge
            - spheremedium
            - spheresmall
            - stamp
            - stanfordbunny
            - stapler
            - teapot
            - toothbrush
            - toothpaste
            - toruslarge
            - torusmedium
            - torussmall
            - train
            - watch
            - waterbottle
            - wineglass
          - type: string
            pattern: ^obj_[0-9a-f]{24}$
          title: Name
      responses:
        '200':
          description: Successful Response
          content:
            model/gltf-binary:
              schema:
                type: string
                format: binary
        '404':
          description: unknown object (nearest names given)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: Validation Error
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/HTTPValidationError'
  /v1/objects:
    post:
      tags:
      - objects
      summary: 'Upload a mesh (GLB/glTF, OBJ, STL, PLY): get an object id to use in POST /v1/motions'
      operationId: post_object_v1_objects_post
      parameters:
      - name: format
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'glb, gltf, obj, stl or ply (default: from filename, Content-Type or the bytes)'
          enum:
          - glb
          - gltf
          - obj
          - stl
          - ply
          title: Format
        description: 'glb, gltf, obj, stl or ply (default: from filename, Content-Type or the bytes)'
      - name: filename
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 100
            pattern: ^[A-Za-z0-9](\.?[A-Za-z0-9_ -])*\.(glb|gltf|obj|stl|ply|GLB|GLTF|OBJ|STL|PLY)$
          - type: 'null'
          description: 'the file''s name, for its extension only (no path: ''/'', ''\\'' and ''..'' are
            refused)'
          title: Filename
        description: 'the file''s name, for its extension only (no path: ''/'', ''\\'' and ''..'' are
          refused)'
      - name: name
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 64
            pattern: ^[A-Za-z0-9](\.?[A-Za-z0-9_ -])*$
          - type: 'null'
          description: a label (letters, digits, '.', '_', '-', ' ')
          title: Name
        description: a label (letters, digits, '.', '_', '-', ' ')
      - name: units
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'the file''s length unit (default: inferred from the size)'
          enum:
          - m
          - cm
          - mm
          - in
          title: Units
        description: 'the file''s length unit (default: inferred from the size)'
      - name: scale
        in: query
        required: false
        schema:
          type: number
          maximum: 1000
          exclusiveMinimum: 0
          description: multiplies the units
          default: 1.0
          title: Scale
        description: multiplies the units
      - name: up
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'the file''s up axis (default: +y for glb/gltf/obj, +z for stl/ply; auto: the most
            stable flat side down)'
          enum:
          - +y
          - -y
          - +z
          - -z
          - +x
          - -x
          - auto
          title: Up
        description: 'the file''s up axis (default: +y for glb/gltf/obj, +z for stl/ply; auto: the most
          stable flat side down)'
      - name: grasp
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'one_hand or two_hands (default: from the size)'
          enum:
          - one_hand
          - two_hands
          title: Grasp
        description: 'one_hand or two_hands (default: from the size)'
      - name: intents
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 400
            pattern: ^(pass|offhand|lift|inspect|drink|pour|toast|eat|peel|brush|squeeze|see|takepicture|browse|wear|clean|call|play|fly|on|cook|chop|use|staple|stamp|screw|shake|open|set)(,(pass|offhand|lift|inspect|drink|pour|toast|eat|peel|brush|squeeze|see|takepicture|browse|wear|clean|call|play|fly|on|cook|chop|use|staple|stamp|screw|shake|open|set))*$
          - type: 'null'
          description: 'comma-separated intents it supports (default: inferred from its kind)'
          title: Intents
        description: 'comma-separated intents it supports (default: inferred from its kind)'
      - name: use_point
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 100
            pattern: ^-?[0-9]{1,6}(\.[0-9]{1,9})?,-?[0-9]{1,6}(\.[0-9]{1,9})?,-?[0-9]{1,6}(\.[0-9]{1,9})?$
          - type: 'null'
          description: 'x,y,z: the functional point in the file''s coordinates (default: inferred: a rim,
            a cap, a working end)'
          title: Use Point
        description: 'x,y,z: the functional point in the file''s coordinates (default: inferred: a rim,
          a cap, a working end)'
      responses:
        '201':
          description: Successful Response
        '200':
          description: already stored (the same file and options)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ObjectUpload'
        '413':
          description: over IMOS_OBJECT_MAX_UPLOAD_BYTES or the face limit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '415':
          description: not one of the accepted formats
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: 'what the file''s contents make wrong, in details[].type: empty, not_a_mesh, unknown_format,
            not_finite, degenerate, non_manifold, implausible_size, external_reference, no_grasp_site,
            unprocessable_mesh (not a mesh, empty, degenerate, non-manifold beyond repair, an implausible
            size, external file references); or an option out of its pattern'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          description: uploads busy (Retry-After)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
      requestBody:
        required: true
        content:
          model/gltf-binary:
            schema:
              type: string
              format: binary
          model/gltf+json:
            schema:
              type: string
              format: binary
          model/obj:
            schema:
              type: string
              format: binary
          model/stl:
            schema:
              type: string
              format: binary
          model/ply:
            schema:
              type: string
              format: binary
          application/octet-stream:
            schema:
              type: string
              format: binary
  /v1/objects/{object_id}:
    get:
      tags:
      - objects
      summary: 'An uploaded object: what was inferred, the condition mapping, links'
      operationId: get_uploaded_v1_objects__object_id__get
      parameters:
      - name: object_id
        in: path
        required: true
        schema:
          type: string
          maxLength: 28
          pattern: ^obj_[0-9a-f]{24}$
          examples:
          - obj_0123456789abcdef01234567
          title: Object Id
      responses:
        '200':
          description: Successful Response
        '404':
          description: no uploaded object has this id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: Validation Error
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/HTTPValidationError'
  /healthz:
    get:
      tags:
      - operations
      summary: 'Liveness: the process answers'
      operationId: healthz_healthz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /readyz:
    get:
      tags:
      - operations
      summary: 'Readiness: the model is loaded and warmed (503 until then)'
      operationId: readyz_readyz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Readiness'
        '503':
          description: 'not ready: loading, or failed (with the reason)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Readiness'
  /metrics:
    get:
      tags:
      - operations
      summary: Prometheus metrics
      operationId: metrics_metrics_get
      responses:
        '200':
          description: Successful Response
          content:
            text/plain:
              schema:
                type: string
  /viewer:
    get:
      tags:
      - viewer
      summary: A web page that generates and plays motions
      operationId: viewer_viewer_get
      responses:
        '200':
          description: Successful Response
          content:
            text/html:
              schema:
                type: string
components:
  schemas:
    BodyInfo:
      properties:
        model:
          type: string
          title: Model
        rig:
          type: string
          title: Rig
        shape:
          additionalProperties:
            $ref: '#/components/schemas/ShapeParam'
          type: object
          title: Shape
      type: object
      required:
      - model
      - rig
      - shape
      title: BodyInfo
    ConditionNearest:
      properties:
        object:
          type: string
          title: Object
        distance:
          type: number
          title: Distance
          description: 'shape-descriptor distance (0: the same shape and size)'
      type: object
      required:
      - object
      - distance
      title: ConditionNearest
    ConditionWeight:
      properties:
        object:
          type: string
          title: Object
          description: a library object
        weight:
          type: number
          title: Weight
      type: object
      required:
      - object
      - weight
      title: ConditionWeight
    Convention:
      properties:
        handedness:
          type: string
          title: Handedness
          description: right
        up:
          type: string
          title: Up
          description: +Y
        forward:
          type: string
          title: Forward
          description: +Z (the character faces +Z)
        left:
          type: string
          title: Left
          description: +X (the character's left hand side)
        units:
          type: string
          title: Units
          description: metres
        rotations:
          type: string
          title: Rotations
          description: unit quaternions [x, y, z, w], local to the parent joint
      type: object
      required:
      - handedness
      - up
      - forward
      - left
      - units
      - rotations
      title: Convention
    ErrorItem:
      properties:
        loc:
          items:
            anyOf:
            - type: string
            - type: integer
          type: array
          title: Loc
          description: 'where: e.g. ["body", "fps"]'
        msg:
          type: string
          title: Msg
        type:
          type: string
          title: Type
        accepted:
          anyOf:
          - {}
          - type: 'null'
          title: Accepted
          description: what is accepted there
        nearest:
          anyOf:
          - items:
              type: string
            type: array
          - type: 'null'
          title: Nearest
          description: nearest valid names
        scores:
          anyOf:
          - items:
              additionalProperties: true
              type: object
            type: array
          - type: 'null'
          title: Scores
          description: 'intent_unresolved: the nearest intents with their cosine similarity to the text
            ([{intent, similarity}])'
      type: object
      required:
      - loc
      - msg
      - type
      title: ErrorItem
    ErrorResponse:
      properties:
        error:
          type: string
          title: Error
          description: 'a short code: invalid_request, unknown_motion, not_ready, ...'
        message:
          type: string
          title: Message
        details:
          items:
            $ref: '#/components/schemas/ErrorItem'
          type: array
          title: Details
        accepted:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Accepted
          description: what the endpoint accepts
      type: object
      required:
      - error
      - message
      title: ErrorResponse
    HTTPValidationError:
      properties:
        detail:
          items:
            $ref: '#/components/schemas/ValidationError'
          type: array
          title: Detail
      type: object
      title: HTTPValidationError
    Health:
      properties:
        status:
          type: string
          const: ok
          title: Status
      type: object
      required:
      - status
      title: Health
    IntentInfo:
      properties:
        name:
          type: string
          title: Name
        objects:
          items:
            type: string
          type: array
          title: Objects
        two_handed_objects:
          items:
            type: string
          type: array
          title: Two Handed Objects
      type: object
      required:
      - name
      - objects
      - two_handed_objects
      title: IntentInfo
    MeshCounts:
      properties:
        vertices:
          type: integer
          title: Vertices
        faces:
          type: integer
          title: Faces
      type: object
      required:
      - vertices
      - faces
      title: MeshCounts
    ModelInfo:
      properties:
        name:
          type: string
          title: Name
        version:
          type: string
          title: Version
        fingerprint:
          type: string
          title: Fingerprint
          description: hash of the model bundle's manifest
        body_model:
          type: string
          title: Body Model
        rig:
          type: string
          title: Rig
        keyframe_fps:
          type: number
          title: Keyframe Fps
          description: the rate of the model's keyframes (output frames are interpolated)
      type: object
      required:
      - name
      - version
      - fingerprint
      - body_model
      - rig
      - keyframe_fps
      title: ModelInfo
    MotionCreate:
      oneOf:
      - required:
        - intent
      - required:
        - segments
      properties:
        intent:
          anyOf:
          - type: string
            enum:
            - pass
            - offhand
            - lift
            - inspect
            - drink
            - pour
            - toast
            - eat
            - peel
            - brush
            - squeeze
            - see
            - takepicture
            - browse
            - wear
            - clean
            - call
            - play
            - fly
            - 'on'
            - cook
            - chop
            - use
            - staple
            - stamp
            - screw
            - shake
            - open
            - set
          - type: string
            maxLength: 64
            minLength: 1
          type: string
          maxLength: 64
          minLength: 1
          title: Intent
          description: 'an intent word (GET /v1/vocabulary), or free text ("take a sip"): resolved to
            the nearest intent by the shipped sentence encoder when its cosine similarity reaches IMOS_INTENT_MIN_SIMILARITY
            (0.40), else 422 (type intent_unresolved) with the nearest intents and their scores; the response
            says what it understood (resolved_intent, intent_similarity)'
          examples:
          - drink
          - take a sip
        segments:
          items:
            $ref: '#/components/schemas/SegmentCreate'
          type: array
          maxItems: 6
          minItems: 1
          title: Segments
          description: 'chained intents for the one object, instead of `intent`: 1 to 6 segments, each
            continuing from the last keyframes of the one before (the object stays in hand; offhand moves
            it to the other hand); the response is one motion with each segment''s frame range (`segments`).
            Each segment has 2-30 keyframes, the chain at most 120 (1 + the sum of keyframes - 1; else
            422, type chain_limit); the grasp''s hands are the first segment''s. ''place'' as the last
            segment puts the object back on the table (anywhere else: 422, type chain_place)'
        object:
          anyOf:
          - type: string
            enum:
            - airplane
            - alarmclock
            - apple
            - banana
            - binoculars
            - bowl
            - camera
            - cubelarge
            - cubemedium
            - cubesmall
            - cup
            - cylinderlarge
            - cylindermedium
            - cylindersmall
            - doorknob
            - duck
            - elephant
            - eyeglasses
            - flashlight
            - flute
            - fryingpan
            - gamecontroller
            - hammer
            - hand
            - headphones
            - knife
            - lightbulb
            - mouse
            - mug
            - phone
            - piggybank
            - pyramidlarge
            - pyramidmedium
            - pyramidsmall
            - scissors
            - spherelarge
            - spheremedium
            - spheresmall
            - stamp
            - stanfordbunny
            - stapler
            - teapot
            - toothbrush
            - toothpaste
            - toruslarge
            - torusmedium
            - torussmall
            - train
            - watch
            - waterbottle
            - wineglass
          - type: string
            pattern: ^obj_[0-9a-f]{24}$
          type: string
          maxLength: 64
          title: Object
          description: an object name (GET /v1/vocabulary), or the id of an uploaded object (POST /v1/objects)
        shape:
          $ref: '#/components/schemas/Shape'
          description: body shape (Anny phenotypes)
        object_position:
          anyOf:
          - items:
              type: number
              maximum: 2.5
              minimum: -2.5
            type: array
            maxItems: 3
            minItems: 3
          - type: 'null'
          title: Object Position
          description: 'where the object stands at the start, metres, in the character''s frame (origin
            on the floor under the root, +Y up, +Z ahead, +X the character''s left); must be within reach
            for the body shape (else 422, type position_reach). Default: the model''s own placement.'
        hands:
          type: string
          enum:
          - auto
          - left
          - right
          - both
          title: Hands
          description: which hand(s) grasp the object
          default: auto
        keyframes:
          type: integer
          maximum: 60.0
          minimum: 2.0
          title: Keyframes
          description: keyframes the model synthesises (the motion's length)
          default: 15
        fps:
          type: number
          maximum: 120.0
          minimum: 1.0
          title: Fps
          description: output frame rate (interpolated)
          default: 30.0
        seed:
          anyOf:
          - type: integer
            maximum: 2147483647.0
            minimum: 0.0
          - type: 'null'
          title: Seed
          description: random seed; the server picks one when left out and returns it. The same request,
            seed and model give the same motion and id.
        num_samples:
          type: integer
          maximum: 16.0
          minimum: 1.0
          title: Num Samples
          description: independent samples (animations)
          default: 1
        format:
          anyOf:
          - type: string
            enum:
            - json
            - glb
            - gltf
            - fbx
            - bvh
          - type: 'null'
          title: Format
          description: 'response format; when left out, chosen by the Accept header (application/json,
            model/gltf-binary, model/gltf+json, application/vnd.autodesk.fbx, application/x-bvh), else
            json. fbx: binary FBX, one take per sample, the scene at fps (501 fbx_unavailable where the
            server has no Blender); bvh: one sample (`sample`) with a prop joint, metres'
        skeleton:
          type: string
          enum:
          - game_engine
          - mixamo
          title: Skeleton
          description: 'glb, gltf, fbx, bvh: the rig the motion is written on: game_engine (Anny''s, Unreal-mannequin
            bone names) or mixamo (Anny''s Mixamo rig of the same body, mixamorig:* bone names)'
          default: game_engine
        sample:
          type: integer
          exclusiveMaximum: 16.0
          minimum: 0.0
          title: Sample
          description: 'bvh: which sample the file holds (a BVH has one take); below num_samples'
          default: 0
        include_mesh:
          type: boolean
          title: Include Mesh
          description: 'glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)'
          default: true
        include_positions:
          type: boolean
          title: Include Positions
          description: 'JSON: world joint positions per frame'
          default: false
        in_place:
          type: boolean
          title: In Place
          description: 'remove the root''s horizontal translation (both x and z: the root stays over the
            origin)'
          default: false
      additionalProperties: false
      type: object
      required:
      - object
      title: MotionCreate
      description: 'A motion synthesis request. Limits: keyframes 2-60, fps 1-120, num_samples 1-16,

        num_samples x keyframes <= 240, frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES (1000 by default),

        object_position within reach, request body <= IMOS_MAX_BODY_BYTES (16 KiB by default). Types are

        strict: integers are JSON integers, booleans JSON booleans, numbers JSON numbers.'
      examples:
      - intent: drink
        object: mug
        seed: 3
      - format: glb
        hands: right
        intent: pass
        num_samples: 2
        object: camera
        object_position:
        - 0.25
        - 0.9
        - 0.35
        shape:
          gender: 0.2
          height: 0.8
      - object: mug
        seed: 3
        segments:
        - intent: lift
        - intent: drink
        - intent: pass
          keyframes: 20
    MotionResponse:
      properties:
        id:
          type: string
          pattern: ^[0-9a-f]{32}$
          title: Id
          description: 'deterministic id: same request, seed and model give the same id'
        seed:
          type: integer
          title: Seed
        resolved_intent:
          type: string
          title: Resolved Intent
          description: the intent the motion was made for (the request's word, or what its free text was
            resolved to)
        intent_similarity:
          type: number
          title: Intent Similarity
          description: cosine similarity of the request's free text to resolved_intent (1 for a vocabulary
            word)
        intent_text:
          anyOf:
          - type: string
          - type: 'null'
          title: Intent Text
          description: the request's free text (null for a vocabulary word)
        model:
          $ref: '#/components/schemas/ModelInfo'
        fps:
          type: number
          title: Fps
        num_frames:
          type: integer
          title: Num Frames
        duration_s:
          type: number
          title: Duration S
        convention:
          $ref: '#/components/schemas/Convention'
          description: 'Public frame: glTF''s, right-handed, +Y up, metres, the character facing +Z, its
            left at +X. Rotations are unit quaternions [x, y, z, w], local to the parent joint (node-local
            = bind rotation composed with the motion''s rotation, exactly what the glTF animates).'
        request:
          $ref: '#/components/schemas/MotionSpec'
        skeleton:
          $ref: '#/components/schemas/Skeleton'
        samples:
          items:
            $ref: '#/components/schemas/Sample'
          type: array
          title: Samples
        timings_ms:
          additionalProperties:
            type: number
          type: object
          title: Timings Ms
          description: server time per stage, milliseconds (generation stages as of when the motion was
            made; export and total for this response)
        cached:
          type: boolean
          title: Cached
          description: served from the motion store (not generated for this request)
        links:
          additionalProperties:
            type: string
          type: object
          title: Links
          description: URLs of this motion as json, glb and gltf
        segments:
          anyOf:
          - items:
              $ref: '#/components/schemas/SegmentRange'
            type: array
          - type: 'null'
          title: Segments
          description: 'chained intents: each segment''s intent and its keyframes and output frames on
            the motion''s one time line'
      type: object
      required:
      - id
      - seed
      - resolved_intent
      - intent_similarity
      - model
      - fps
      - num_frames
      - duration_s
      - convention
      - request
      - skeleton
      - samples
      - timings_ms
      - cached
      - links
      title: MotionResponse
    MotionSpec:
      properties:
        intent:
          type: string
          title: Intent
        object:
          type: string
          title: Object
        shape:
          additionalProperties:
            type: number
          type: object
          title: Shape
        object_position:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Object Position
        hands:
          type: string
          title: Hands
        keyframes:
          type: integer
          title: Keyframes
        fps:
          type: number
          title: Fps
        seed:
          type: integer
          title: Seed
        num_samples:
          type: integer
          title: Num Samples
        in_place:
          type: boolean
          title: In Place
        intent_text:
          anyOf:
          - type: string
          - type: 'null'
          title: Intent Text
          description: the request's intent in the user's words, when it was not a vocabulary word (`intent`
            is what it was resolved to)
        intent_similarity:
          anyOf:
          - type: number
          - type: 'null'
          title: Intent Similarity
          description: cosine similarity of intent_text to the resolved intent (not part of the id)
        segments:
          anyOf:
          - items:
              additionalProperties: true
              type: object
            type: array
          - type: 'null'
          title: Segments
          description: 'chained intents: [{intent, keyframes}] per segment (`intent` is then theirs joined
            by ''+'', `keyframes` the chain''s)'
      additionalProperties: false
      type: object
      required:
      - intent
      - object
      - shape
      - object_position
      - hands
      - keyframes
      - fps
      - seed
      - num_samples
      - in_place
      title: MotionSpec
      description: 'A request normalised: every default filled in, numbers rounded. It (with the model''s

        name, version and fingerprint) determines the motion and its id.'
    ObjectCondition:
      properties:
        descriptor:
          type: string
          title: Descriptor
        nearest:
          items:
            $ref: '#/components/schemas/ConditionNearest'
          type: array
          title: Nearest
          description: the library objects it resembles most, nearest first
        by_intent:
          additionalProperties:
            items:
              $ref: '#/components/schemas/ConditionWeight'
            type: array
          type: object
          title: By Intent
          description: 'per supported intent: the blend of library one-hots the networks are conditioned
            on'
      type: object
      required:
      - descriptor
      - nearest
      - by_intent
      title: ObjectCondition
    ObjectInfo:
      properties:
        name:
          type: string
          title: Name
        category:
          type: string
          title: Category
        grasp_type:
          type: string
          title: Grasp Type
        two_handed:
          type: boolean
          title: Two Handed
        extents:
          items:
            type: number
          type: array
          maxItems: 3
          minItems: 3
          title: Extents
          description: x, y, z size, metres
        vertices:
          type: integer
          title: Vertices
        faces:
          type: integer
          title: Faces
        sites:
          items:
            additionalProperties:
              type: string
            type: object
          type: array
          title: Sites
        points:
          items:
            type: string
          type: array
          title: Points
        intents:
          items:
            type: string
          type: array
          title: Intents
        mesh:
          type: string
          title: Mesh
          description: URL of the mesh (glb)
      type: object
      required:
      - name
      - category
      - grasp_type
      - two_handed
      - extents
      - vertices
      - faces
      - sites
      - points
      - intents
      - mesh
      title: ObjectInfo
    ObjectTrack:
      properties:
        name:
          type: string
          title: Name
        mesh:
          type: string
          title: Mesh
          description: 'URL of the object''s mesh (glb, object frame: origin at the base centre, +Y up)'
        translation:
          items:
            items:
              type: number
            type: array
            maxItems: 3
            minItems: 3
          type: array
          title: Translation
          description: 'per frame: the object frame''s origin in the world'
        rotation:
          items:
            items:
              type: number
            type: array
            maxItems: 4
            minItems: 4
            description: unit quaternion [x, y, z, w]
          type: array
          title: Rotation
          description: 'per frame: object frame -> world'
      type: object
      required:
      - name
      - mesh
      - translation
      - rotation
      title: ObjectTrack
    ObjectUpload:
      properties:
        id:
          type: string
          pattern: ^obj_[0-9a-f]{24}$
          title: Id
          description: 'content-addressed: the same file and options give the same id'
        name:
          type: string
          title: Name
        created:
          type: boolean
          title: Created
          description: false when this file was already stored (the stored object is returned)
        kind:
          type: string
          enum:
          - mug
          - vessel
          - bottle
          - tool
          - stick
          - ball
          - box
          title: Kind
        intents:
          items:
            type: string
          type: array
          title: Intents
          description: the intents it supports (given, or inferred from its kind)
        grasp:
          type: string
          enum:
          - one_hand
          - two_hands
          title: Grasp
        extents:
          items:
            type: number
          type: array
          maxItems: 3
          minItems: 3
          title: Extents
          description: x, y, z size in the object frame, metres
        mesh:
          $ref: '#/components/schemas/MeshCounts'
          description: the full mesh the outputs show
        decimated:
          $ref: '#/components/schemas/MeshCounts'
          description: the mesh the grasp and the optimizer use (~300 vertices)
        sites:
          items:
            $ref: '#/components/schemas/UploadedSite'
          type: array
          title: Sites
        points:
          additionalProperties:
            items:
              type: number
            type: array
            maxItems: 3
            minItems: 3
          type: object
          title: Points
          description: 'functional points, object frame: use (what the intent brings to the body), top,
            ...'
        condition:
          $ref: '#/components/schemas/ObjectCondition'
        inferred:
          additionalProperties: true
          type: object
          title: Inferred
          description: units, up axis, orientation, size check, kind and how each was found; rotation
            and translation take the file's coordinates (times metres_per_unit) to the object frame
        source:
          additionalProperties: true
          type: object
          title: Source
          description: 'the file as uploaded: format, bytes, vertices, faces, repair'
        links:
          additionalProperties:
            type: string
          type: object
          title: Links
          description: self (this document) and mesh (glb)
        timings_ms:
          anyOf:
          - additionalProperties:
              type: number
            type: object
          - type: 'null'
          title: Timings Ms
          description: 'POST: server time per stage'
      type: object
      required:
      - id
      - name
      - created
      - kind
      - intents
      - grasp
      - extents
      - mesh
      - decimated
      - sites
      - points
      - condition
      - inferred
      - source
      - links
      title: ObjectUpload
      description: 'An uploaded object: its id (use it as `object` in POST /v1/motions) and what was inferred.'
    Readiness:
      properties:
        ready:
          type: boolean
          title: Ready
        state:
          type: string
          enum:
          - starting
          - loading
          - warming
          - ready
          - failed
          title: State
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
        model:
          anyOf:
          - $ref: '#/components/schemas/ModelInfo'
          - type: 'null'
        load_s:
          anyOf:
          - type: number
          - type: 'null'
          title: Load S
      type: object
      required:
      - ready
      - state
      title: Readiness
    Sample:
      properties:
        index:
          type: integer
          title: Index
        num_frames:
          type: integer
          title: Num Frames
        root_translation:
          items:
            items:
              type: number
            type: array
            maxItems: 3
            minItems: 3
          type: array
          title: Root Translation
          description: 'per frame: world position of the root joint'
        rotations:
          items:
            items:
              items:
                type: number
              type: array
              maxItems: 4
              minItems: 4
              description: unit quaternion [x, y, z, w]
            type: array
          type: array
          title: Rotations
          description: 'per frame, per joint: node-local rotation'
        positions:
          anyOf:
          - items:
              items:
                items:
                  type: number
                type: array
                maxItems: 3
                minItems: 3
              type: array
            type: array
          - type: 'null'
          title: Positions
          description: 'per frame, per joint: world position (only with include_positions)'
        object:
          $ref: '#/components/schemas/ObjectTrack'
        holding:
          items:
            type: string
            enum:
            - none
            - left
            - right
            - both
          type: array
          title: Holding
          description: 'per frame: the hand(s) holding the object'
        flags:
          items:
            type: string
          type: array
          title: Flags
          description: flags from the object optimizer and the runtime
      type: object
      required:
      - index
      - num_frames
      - root_translation
      - rotations
      - object
      - holding
      - flags
      title: Sample
    SegmentCreate:
      properties:
        intent:
          type: string
          enum:
          - pass
          - offhand
          - lift
          - inspect
          - drink
          - pour
          - toast
          - eat
          - peel
          - brush
          - squeeze
          - see
          - takepicture
          - browse
          - wear
          - clean
          - call
          - play
          - fly
          - 'on'
          - cook
          - chop
          - use
          - staple
          - stamp
          - screw
          - shake
          - open
          - set
          - place
          maxLength: 64
          title: Intent
          description: 'an intent word (GET /v1/vocabulary), or ''place'' as the last segment: put the
            object back on the table (the hand returns to its grasp there and lets go; not a trained intent)'
        keyframes:
          type: integer
          maximum: 30.0
          minimum: 2.0
          title: Keyframes
          description: 'the segment''s keyframes, its first being the previous segment''s last (the join);
            default: the request''s keyframes'
      additionalProperties: false
      type: object
      required:
      - intent
      title: SegmentCreate
      description: 'One intent of a chain: it continues from where the previous segment left the body.'
    SegmentRange:
      properties:
        index:
          type: integer
          title: Index
        intent:
          type: string
          title: Intent
        keyframes:
          type: integer
          title: Keyframes
        keyframe_range:
          items:
            type: integer
          type: array
          title: Keyframe Range
          description: '[first, last] keyframe of the chain (joins are shared)'
        frame_start:
          type: integer
          title: Frame Start
          description: first output frame of the segment
        frame_end:
          type: integer
          title: Frame End
          description: one past its last output frame (the next segment's frame_start)
        start_s:
          type: number
          title: Start S
        end_s:
          type: number
          title: End S
      type: object
      required:
      - index
      - intent
      - keyframes
      - keyframe_range
      - frame_start
      - frame_end
      - start_s
      - end_s
      title: SegmentRange
    Shape:
      properties:
        gender:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Gender
          description: 0 female .. 1 male
          default: 0.5
        age:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Age
          description: 0 child .. 0.5 adult (25) .. 1 old (90)
          default: 0.5
        muscle:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Muscle
          description: 0 .. 1
          default: 0.5
        weight:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Weight
          description: 0 thin .. 1 heavy
          default: 0.5
        height:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Height
          description: 0 short .. 1 tall
          default: 0.5
        proportions:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Proportions
          description: 0 .. 1 (idealised proportions)
          default: 0.5
      additionalProperties: false
      type: object
      title: Shape
      description: Anny phenotype values, each in [0, 1]; any left out take the default 0.5.
    ShapeParam:
      properties:
        min:
          type: number
          title: Min
        max:
          type: number
          title: Max
        default:
          type: number
          title: Default
        description:
          type: string
          title: Description
      type: object
      required:
      - min
      - max
      - default
      - description
      title: ShapeParam
    Skeleton:
      properties:
        joints:
          items:
            type: string
          type: array
          title: Joints
          description: joint names; joint j is glTF node j
        parents:
          items:
            type: integer
          type: array
          title: Parents
          description: parent index per joint, -1 for the root
        bind_translations:
          items:
            items:
              type: number
            type: array
            maxItems: 3
            minItems: 3
          type: array
          title: Bind Translations
          description: rest (bind) local translation of each joint in its parent, metres
        bind_rotations:
          items:
            items:
              type: number
            type: array
            maxItems: 4
            minItems: 4
            description: unit quaternion [x, y, z, w]
          type: array
          title: Bind Rotations
          description: rest (bind) local rotation of each joint in its parent
      type: object
      required:
      - joints
      - parents
      - bind_translations
      - bind_rotations
      title: Skeleton
    UploadedSite:
      properties:
        name:
          type: string
          title: Name
        hand:
          type: string
          enum:
          - left
          - right
          - any
          title: Hand
        position:
          items:
            type: number
          type: array
          maxItems: 3
          minItems: 3
          title: Position
          description: palm centre target, object frame, metres
        palm_normal:
          items:
            type: number
          type: array
          maxItems: 3
          minItems: 3
          title: Palm Normal
          description: unit, from the palm into the object
        thumb_dir:
          items:
            type: number
          type: array
          maxItems: 3
          minItems: 3
          title: Thumb Dir
          description: unit, across the palm from the little finger to the thumb
      type: object
      required:
      - name
      - hand
      - position
      - palm_normal
      - thumb_dir
      title: UploadedSite
    ValidationError:
      properties:
        loc:
          items:
            anyOf:
            - type: string
            - type: integer
          type: array
          title: Location
        msg:
          type: string
          title: Message
        type:
          type: string
          title: Error Type
        input:
          title: Input
        ctx:
          type: object
          title: Context
      type: object
      required:
      - loc
      - msg
      - type
      title: ValidationError
    Vocabulary:
      properties:
        intents:
          items:
            $ref: '#/components/schemas/IntentInfo'
          type: array
          title: Intents
        objects:
          items:
            $ref: '#/components/schemas/ObjectInfo'
          type: array
          title: Objects
        pairs:
          items:
            items:
              type: string
            type: array
          type: array
          title: Pairs
        body:
          $ref: '#/components/schemas/BodyInfo'
        hands:
          items:
            type: string
          type: array
          title: Hands
        formats:
          additionalProperties:
            type: string
          type: object
          title: Formats
        limits:
          additionalProperties: true
          type: object
          title: Limits
      type: object
      required:
      - intents
      - objects
      - pairs
      - body
      - hands
      - formats
      - limits
      title: Vocabulary
    StreamObject:
      properties:
        name:
          title: Name
          type: string
        mesh:
          description: URL of the object's mesh (glb)
          title: Mesh
          type: string
      required:
      - name
      - mesh
      title: StreamObject
      type: object
    StreamHeaderMessage:
      description: 'The first message: what the frames need and what the motion is.'
      properties:
        id:
          description: 'deterministic id: same request, seed and model give the same id'
          pattern: ^[0-9a-f]{32}$
          title: Id
          type: string
        seed:
          title: Seed
          type: integer
        resolved_intent:
          description: the intent the motion was made for (the request's word, or what its free text was
            resolved to)
          title: Resolved Intent
          type: string
        intent_similarity:
          description: cosine similarity of the request's free text to resolved_intent (1 for a vocabulary
            word)
          title: Intent Similarity
          type: number
        intent_text:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          description: the request's free text (null for a vocabulary word)
          title: Intent Text
        model:
          $ref: '#/components/schemas/ModelInfo'
        fps:
          title: Fps
          type: number
        num_frames:
          title: Num Frames
          type: integer
        duration_s:
          title: Duration S
          type: number
        convention:
          $ref: '#/components/schemas/Convention'
          description: 'Public frame: glTF''s, right-handed, +Y up, metres, the character facing +Z, its
            left at +X. Rotations are unit quaternions [x, y, z, w], local to the parent joint (node-local
            = bind rotation composed with the motion''s rotation, exactly what the glTF animates).'
        request:
          $ref: '#/components/schemas/MotionSpec'
        skeleton:
          $ref: '#/components/schemas/Skeleton'
        type:
          const: header
          title: Type
          type: string
        object:
          $ref: '#/components/schemas/StreamObject'
        num_samples:
          title: Num Samples
          type: integer
      required:
      - id
      - seed
      - resolved_intent
      - intent_similarity
      - model
      - fps
      - num_frames
      - duration_s
      - convention
      - request
      - skeleton
      - type
      - object
      - num_samples
      title: StreamHeaderMessage
      type: object
    StreamFrameSample:
      properties:
        root_translation:
          description: world position of the root joint
          items:
            type: number
          maxItems: 3
          minItems: 3
          title: Root Translation
          type: array
        rotations:
          description: 'per joint: node-local rotation'
          items:
            description: unit quaternion [x, y, z, w]
            items:
              type: number
            maxItems: 4
            minItems: 4
            type: array
          title: Rotations
          type: array
        positions:
          anyOf:
          - items:
              items:
                type: number
              maxItems: 3
              minItems: 3
              type: array
            type: array
          - type: 'null'
          default: null
          description: 'per joint: world position (only with include_positions)'
          title: Positions
        object:
          additionalProperties:
            items:
              type: number
            type: array
          description: translation [3] and rotation [4] of the object frame
          title: Object
          type: object
        holding:
          enum:
          - none
          - left
          - right
          - both
          title: Holding
          type: string
      required:
      - root_translation
      - rotations
      - object
      - holding
      title: StreamFrameSample
      type: object
    StreamFrameMessage:
      description: One output frame of every sample, sent as soon as it exists; frames come in order.
      properties:
        type:
          const: frame
          title: Type
          type: string
        frame:
          description: the frame's number, from 0
          title: Frame
          type: integer
        time_s:
          title: Time S
          type: number
        samples:
          items:
            $ref: '#/components/schemas/StreamFrameSample'
          title: Samples
          type: array
      required:
      - type
      - frame
      - time_s
      - samples
      title: StreamFrameMessage
      type: object
    StreamEndMessage:
      description: 'The last message: the motion is stored; the links fetch what POST /v1/motions returns.'
      properties:
        type:
          const: end
          title: Type
          type: string
        id:
          pattern: ^[0-9a-f]{32}$
          title: Id
          type: string
        links:
          additionalProperties:
            type: string
          description: URLs of this motion as json, glb and gltf
          title: Links
          type: object
        flags:
          description: 'per sample: flags from the object optimizer and the runtime'
          items:
            items:
              type: string
            type: array
          title: Flags
          type: array
        cached:
          description: streamed from the motion store (not generated for this request)
          title: Cached
          type: boolean
        timings_ms:
          additionalProperties:
            type: number
          description: 'server time per stage; first_frame: from the request''s arrival to the first frame''s
            bytes handed to the socket'
          title: Timings Ms
          type: object
      required:
      - type
      - id
      - links
      - flags
      - cached
      - timings_ms
      title: StreamEndMessage
      type: object
tags:
- name: motions
  description: generate and fetch motions
- name: vocabulary
  description: what can be asked for
- name: objects
  description: 'your own objects: upload a mesh, use its id as object'
- name: operations
  description: probes and metrics
- name: viewer
  description: a web page that plays motions
